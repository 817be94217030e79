"""The compiled pieces; everything else about the package is in pyproject.toml.

- support/_detmath.c: the deterministic elementary functions (docs/architecture.md, "Determinism").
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
# same bits on every CPU, for the C library of support/ and for the modules mypyc writes in C alike.
STRICT_FP = ["-ffp-contract=off", "-fno-fast-math", "-fno-unsafe-math-optimizations"]
COMPILED = [  # keep in step with support/compiled.py: MODULES
    "agents/control_math.py",
    "agents/perception.py",
    "agents/pairing.py",
    "agents/controller.py",
    "bus_schema/messages.py",
]


class StrictBuild(build_ext):
    def build_extensions(self) -> None:
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, *STRICT_FP]
        super().build_extensions()
        # the sha256 of each source as compiled, beside it: bus_schema/_build.py refuses a module whose source
        # has changed since (a rebuild writes it again; an interpreted build writes none)
        built = {m for m in COMPILED if os.environ.get("SWARMSPLIT_PURE") != "1"}
        for package in {m.split("/")[0] for m in COMPILED}:
            mine = {Path(m).stem: hashlib.sha256(Path(m).read_bytes()).hexdigest() for m in sorted(built)
                    if m.startswith(package + "/")}  # fmt: skip
            record = Path(package) / "_compiled.json"
            if mine:
                record.write_text(json.dumps(mine, indent=1, sort_keys=True) + "\n")
            else:
                record.unlink(missing_ok=True)


extensions = [Extension("support._detmath", ["support/_detmath.c"], extra_compile_args=["-O2"])]
if os.environ.get("SWARMSPLIT_PURE") != "1":
    from mypyc.build import mypycify

    extensions += mypycify(COMPILED, opt_level="3")

setup(ext_modules=extensions, cmdclass={"build_ext": StrictBuild})
