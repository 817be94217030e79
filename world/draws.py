"""The run's random numbers, made here from a PCG64 stream's raw 64-bit words.

numpy keeps its bit generators stable from release to release (NEP 19), not the distributions a `Generator`
draws from them: those may change, and its normal and exponential draws take their tails from the C
library's log, which differs between CPUs (docs/architecture.md, "Determinism"). So every distribution a run
uses is computed here from the raw words, in IEEE arithmetic and the deterministic functions of
runtime/detmath.py: a seed gives the same draws with any numpy and on any machine.
"""

from __future__ import annotations

import numpy as np

from swarmsplit.world import kernels

_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53: the top 53 bits of a word as a double in [0, 1), as numpy does


class Draws:
    """One independent stream of random numbers (one per model of the world, spawned from the run's seed)."""

    def __init__(self, seed: np.random.SeedSequence | int) -> None:
        self._bits = np.random.PCG64(seed)

    def uniforms(self, size: int | tuple[int, ...]) -> np.ndarray:
        """Uniform in [0, 1): the top 53 bits of each word."""
        n = int(np.prod(size)) if isinstance(size, tuple) else int(size)
        words = self._bits.random_raw(n) if n else np.empty(0, dtype=np.uint64)
        return ((words >> np.uint64(11)).astype(np.float64) * _TO_UNIT).reshape(size)

    def uniforms_in(self, low: float, high: float, size: int | tuple[int, ...]) -> np.ndarray:
        """Uniform in [low, high)."""
        return low + (high - low) * self.uniforms(size)

    def normals(self, size: int | tuple[int, ...]) -> np.ndarray:
        """Standard normal draws by the Box-Muller transform: two uniforms give two normals."""
        n = int(np.prod(size)) if isinstance(size, tuple) else int(size)
        pairs = (n + 1) // 2
        return kernels.box_muller(self.uniforms(2 * pairs))[:n].reshape(size)

    def exponentials(self, scale: float, size: int) -> np.ndarray:
        """Exponential draws of mean `scale`: -scale log(1 - U)."""
        return scale * kernels.neg_log_1m(self.uniforms(size))

    def subset(self, n: int, k: int) -> np.ndarray:
        """k distinct indices out of range(n), uniformly, in increasing order (a partial Fisher-Yates shuffle)."""
        return kernels.partial_shuffle(n, min(k, n), self.uniforms(min(k, n)))
