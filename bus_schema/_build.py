"""Whether the compiled modules of this checkout were compiled from the sources on disk.

setup.py compiles the robot's hot path with mypyc into modules that sit beside their .py files and that Python
imports first: after a .py is edited (or a pull), the old compiled module would run instead of the code on
disk, silently. The build records the sha256 of each source it compiled (`_compiled.json` in the package); a
package with compiled modules calls `refuse_stale` at import, so that a changed source is an error naming the
rebuild command instead.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import json
from pathlib import Path

REBUILD = "pip install --no-build-isolation --no-deps -e .  (SWARMSPLIT_PURE=1 builds without compiling)"


def refuse_stale(package_dir: str | Path, modules: tuple[str, ...]) -> None:
    """ImportError if a compiled `module` of the package was compiled from another source than the one on disk."""
    here = Path(package_dir)
    try:
        recorded = json.loads((here / "_compiled.json").read_text())
    except (OSError, ValueError):
        recorded = {}
    for name in modules:
        if not any((here / f"{name}{suffix}").exists() for suffix in importlib.machinery.EXTENSION_SUFFIXES):
            continue  # interpreted: the source is what runs
        source = here / f"{name}.py"
        if source.exists() and recorded.get(name) != hashlib.sha256(source.read_bytes()).hexdigest():
            raise ImportError(
                f"{here.name}/{name}: compiled from another source than {source} (edited since?): "
                f"the old code would run; rebuild it: {REBUILD}"
            )
