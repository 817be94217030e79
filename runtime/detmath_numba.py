"""runtime/detmath.py's functions for compiled (numba) kernels: the same C symbols, so that a kernel computes the
same bits as the Python that calls detmath (docs/architecture.md, "Determinism").

The world's kernels (world/kernels.py) and the controller's batched step (agents/batched.py) both call these. Robot
processes never load this module (it loads numba; tests/unit/test_architecture.py).
"""

from __future__ import annotations

import llvmlite.binding as llvm
from numba import types

from swarmsplit.runtime import detmath

llvm.load_library_permanently(detmath.library_path())  # the symbols resolve by name, also from numba's cache
_unary, _binary = types.float64(types.float64), types.float64(types.float64, types.float64)
sin = types.ExternalFunction(detmath.SYMBOLS["sin"], _unary)
cos = types.ExternalFunction(detmath.SYMBOLS["cos"], _unary)
exp = types.ExternalFunction(detmath.SYMBOLS["exp"], _unary)
log = types.ExternalFunction(detmath.SYMBOLS["log"], _unary)
atan2 = types.ExternalFunction(detmath.SYMBOLS["atan2"], _binary)
