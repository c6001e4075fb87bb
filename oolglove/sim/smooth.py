"""Smooth (C-infinity) building blocks for ground-truth trajectories, evaluable at any time.

Everything here is a pure function of time (seconds) plus a seed, so a trajectory can be
evaluated in chunks, in any order, at arbitrary (jittered) instants, and numerically
differentiated accurately.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def _psi(x: np.ndarray) -> np.ndarray:
    """exp(-1/x) for x > 0, 0 otherwise (C-infinity, all derivatives 0 at 0)."""
    x = np.asarray(x, float)
    pos = x > 0.0
    return np.where(pos, np.exp(-1.0 / np.where(pos, x, 1.0)), 0.0)


def smoothstep(u: np.ndarray) -> np.ndarray:
    """C-infinity step from 0 (u <= 0) to 1 (u >= 1); every derivative vanishes at both ends."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    a, b = _psi(u), _psi(1.0 - u)
    return a / (a + b)


def ramp_in(t: np.ndarray, t_start: float, duration: float) -> np.ndarray:
    """Smooth envelope: 0 before ``t_start`` (s), 1 after ``t_start + duration``."""
    return smoothstep((np.asarray(t, float) - t_start) / duration)


Sampler = Callable[[np.random.Generator, np.ndarray], np.ndarray]


class KeyframeChannel:
    """A d-dimensional C-infinity signal through random keyframes.

    Keyframe k sits at ``t0 + k * period`` (s); keyframe 0 holds ``start`` (and so does every
    t < t0). Keyframe values k >= 1 come from ``sampler(rng, k_array) -> (n, d)``, with rng
    seeded by ``(seed, key, block)`` so values depend only on (seed, key, k). Between
    keyframes the signal holds for ``hold`` of the period, then moves with
    :func:`smoothstep`.
    """

    _BLOCK = 64

    def __init__(
        self,
        seed: int,
        key: int,
        t0: float,
        period: float,
        start: np.ndarray,
        sampler: Sampler,
        hold: float = 0.0,
    ) -> None:
        self.seed, self.key, self.t0, self.period = int(seed), int(key), float(t0), float(period)
        self.start = np.atleast_1d(np.asarray(start, float))
        self.sampler = sampler
        self.hold = float(hold)
        self._cache: dict[int, np.ndarray] = {}

    def _block(self, b: int) -> np.ndarray:
        if b not in self._cache:
            rng = np.random.default_rng([self.seed, self.key, b])
            ks = np.arange(b * self._BLOCK, (b + 1) * self._BLOCK)
            vals = np.asarray(self.sampler(rng, ks), float).reshape(len(ks), -1)
            if b == 0:
                vals[0] = self.start
            self._cache[b] = vals
            if len(self._cache) > 16:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[b]

    def values(self, k: np.ndarray) -> np.ndarray:
        """Keyframe values (n, d) for integer keyframe indices k >= 0."""
        k = np.asarray(k, int)
        out = np.empty((k.size, self.start.size))
        blocks = k // self._BLOCK
        for b in np.unique(blocks):
            sel = blocks == b
            out[sel] = self._block(int(b))[k[sel] - b * self._BLOCK]
        return out

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Signal (..., d) at times t (...,) seconds."""
        t = np.asarray(t, float)
        u = np.maximum((t.ravel() - self.t0) / self.period, 0.0)
        k = np.floor(u).astype(int)
        tau = u - k
        s = smoothstep((tau - self.hold) / max(1.0 - self.hold, 1e-9))[:, None]
        a, b = self.values(k), self.values(k + 1)
        return (a + (b - a) * s).reshape((*t.shape, self.start.size))
