"""The compiled pieces; everything else about the package is in pyproject.toml.

- runtime/_detmath.c: the deterministic elementary functions (docs/architecture.md, "Determinism").
- The robot's hot path compiled from its Python source by mypyc (docs/performance.md): the controller's
  modules and the bus messages. The .py files stay the one source; the compiled modules sit beside them and
  are what Python imports (bus_schema/_build.py refuses one whose source has changed since it was compiled:
  rebuild with the command it names). SWARMSPLIT_PURE=1 at build time skips mypyc, leaving the same code
  interpreted (bit for bit the same runs, tests/unit/test_compiled.py).
"""

import hashlib
import json
import os
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# IEEE-754 arithmetic as written: no fused multiply-add contracted from a * b + c (GCC contracts by default where
# the CPU has FMA, e.g. aarch64 or -march=native) and no fast-math reassociation. These are what make a run the
# same bits on every CPU, for the C library of runtime/ and for the modules mypyc writes in C alike.
STRICT_FP = ["-ffp-contract=off", "-fno-fast-math", "-fno-unsafe-math-optimizations"]
COMPILED = [  # the robot's hot path; each package with one calls bus_schema/_build.py: refuse_stale at import
    "agents/control_math.py",
    "agents/perception.py",
    "agents/pairing.py",
    "agents/controller.py",
    "bus_schema/messages.py",
]
LINKED = ("agents", "bus_schema", "runtime")  # the folders the compiled modules import from, under swarmsplit/
PURE = os.environ.get("SWARMSPLIT_PURE") == "1"


def staged(paths: list[str]) -> list[str]:
    """The sources as mypyc must see them: mypy names a module by its folders, and the folders are installed under
    `swarmsplit` (pyproject.toml's package-dir), so they are linked under a `swarmsplit/` of build/ and
    `agents/controller.py` is compiled as `swarmsplit.agents.controller`."""
    root = Path("build", "mypyc-src", "swarmsplit")
    root.mkdir(parents=True, exist_ok=True)
    (root / "__init__.py").write_text("")  # the package, to mypy; the real swarmsplit/__init__.py imports lazily
    for folder in LINKED:
        link = root / folder
        if not link.is_symlink():
            link.symlink_to(Path(folder).resolve(), target_is_directory=True)
    return [str(root / p) for p in paths]


class StrictBuild(build_ext):
    def build_extensions(self) -> None:
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, *STRICT_FP]
        super().build_extensions()
        # the sha256 of each source as compiled, beside it: bus_schema/_build.py refuses a module whose source
        # has changed since (a rebuild writes it again; an interpreted build writes none)
        built = set() if PURE else set(COMPILED)
        for package in {m.split("/")[0] for m in COMPILED}:
            mine = {
                Path(m).stem: hashlib.sha256(Path(m).read_bytes()).hexdigest()
                for m in sorted(built)
                if m.startswith(package + "/")
            }
            record = Path(package) / "_compiled.json"
            if mine:
                record.write_text(json.dumps(mine, indent=1, sort_keys=True) + "\n")
            else:
                record.unlink(missing_ok=True)


extensions = [Extension("swarmsplit.runtime._detmath", ["runtime/_detmath.c"], extra_compile_args=["-O2"])]
if not PURE:
    from mypyc.build import mypycify

    # one shared library for the group, named inside the package (else mypyc names a top-level module by a hash)
    extensions += mypycify(staged(COMPILED), opt_level="3", group_name="swarmsplit._compiled")

setup(ext_modules=extensions, cmdclass={"build_ext": StrictBuild})
