"""The one compiled piece: support/_detmath.c, the deterministic elementary functions (docs/architecture.md,
"Determinism"). Everything else about the package is in pyproject.toml."""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# IEEE-754 arithmetic as written: no fused multiply-add contracted from a * b + c (GCC contracts by default where
# the CPU has FMA, e.g. aarch64 or -march=native) and no fast-math reassociation. These are what make the
# functions give the same bits on every CPU.
STRICT_FP = ["-ffp-contract=off", "-fno-fast-math", "-fno-unsafe-math-optimizations", "-O2"]


class StrictBuild(build_ext):
    def build_extensions(self) -> None:
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, *STRICT_FP]
        super().build_extensions()


setup(
    ext_modules=[Extension("support._detmath", ["support/_detmath.c"])],
    cmdclass={"build_ext": StrictBuild},
)
