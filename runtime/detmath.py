"""Elementary functions that give the same bits on every CPU: sin, cos, atan2, exp and log.

The C library's versions (what `math` calls) and numpy's vector loops are picked by the CPU at run time and
differ in the last bit between machines (docs/architecture.md, "Determinism"), and a run carries such a bit
forward into every later tick. Everything on a run's path computes these five with this module instead: the
robots through the functions below, the world's compiled kernels through the same C symbols (`SYMBOLS`,
world/kernels.py). sqrt, fmod, hypot, floor and the four operations are exact or correctly rounded everywhere
and stay as they are; `**` on floats calls the C library's pow, so the run's path writes products instead.

Each function is within one unit in the last place of the correctly rounded result (FDLIBM's algorithms,
runtime/_detmath.c); log raises ValueError for x <= 0, as math.log does.
"""

from __future__ import annotations

from swarmsplit.runtime import _detmath
from swarmsplit.runtime._detmath import atan2, cos, exp, log, sin

__all__ = ["SYMBOLS", "atan2", "cos", "exp", "library_path", "log", "sin"]

# the C symbol of each function, for compiled callers (numba's external functions)
SYMBOLS = {
    "sin": "swarmsplit_sin",
    "cos": "swarmsplit_cos",
    "atan2": "swarmsplit_atan2",
    "exp": "swarmsplit_exp",
    "log": "swarmsplit_log",
}


def library_path() -> str:
    """The shared library that exports `SYMBOLS` (the compiled extension module itself)."""
    return str(_detmath.__file__)
