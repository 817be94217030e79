"""How many last bits the CPU's features change: the C library's elementary functions (what `math` calls)
against runtime/detmath.py's, each computed on the same random inputs in a process with the CPU's features
as they are and in one with them held to x86-64-v2 (glibc's FMA and AVX2 builds off, numpy's v3 loops off).

    python -m dev.numerics_levels [--inputs 200000]

docs/architecture.md ("Determinism") quotes its table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

LOWER = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-AVX512F",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
}
FUNCTIONS = ("sin", "cos", "exp", "log", "atan2")


def _values(n: int) -> dict[str, list[str]]:
    """Each function of both libraries on n fixed random inputs, as hex strings of the doubles."""
    import math
    import random

    from swarmsplit.runtime import detmath

    rng = random.Random(1)
    xs = [rng.uniform(-10.0, 10.0) for _ in range(n)]
    ps = [rng.uniform(1e-6, 100.0) for _ in range(n)]
    out = {}
    for lib in (math, detmath):
        for name in FUNCTIONS:
            f = getattr(lib, name)
            vals = (
                [f(a, b) for a, b in zip(xs, ps, strict=True)]
                if name == "atan2"
                else [f(p if name == "log" else x) for x, p in zip(xs, ps, strict=True)]
            )
            out[f"{lib.__name__.split('.')[-1]}.{name}"] = [v.hex() for v in vals]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dev.numerics_levels", description=__doc__.split("\n\n")[0])
    p.add_argument("--inputs", type=int, default=200_000, help="random inputs per function (default: 200000)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(_values(args.inputs)))
        return 0
    cmd = [sys.executable, "-m", "dev.numerics_levels", "--child", "--inputs", str(args.inputs)]
    native = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    lower = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True, env=os.environ | LOWER).stdout)
    print(f"last bits that differ between this CPU's features and x86-64-v2, of {args.inputs} random inputs each\n")
    print("| function | the C library (math) | runtime/detmath.py |")
    print("|---|---|---|")
    for name in FUNCTIONS:
        diff = {
            lib: sum(a != b for a, b in zip(native[f"{lib}.{name}"], lower[f"{lib}.{name}"], strict=True))
            for lib in ("math", "detmath")
        }
        print(f"| {name} | {diff['math']} | {diff['detmath']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
