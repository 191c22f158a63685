"""The sampling side of the sensors: additive noise and quantization, seeded per simulation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtdc_twin.plant import Vector

#: Samples of noise drawn at a time per simulation (the stream is the same whatever it is).
_BLOCK = 1024


class SampledSensors:
    """y = q·round((s + w)/q) with w ~ N(0, σ²) i.i.d. per channel and sample; q = 0 or
    σ = 0 switch the respective part off. The analog low-pass before sampling, if any, is the
    plant's (it acts in continuous time). Each simulation has its own generator, seeded by its
    seed, so that its noise does not depend on the other simulations of a batch.

    Args:
      noise_std: σ per simulation, sensor units, (n,).
      quantization: q per simulation, sensor units, (n,).
      seeds: one seed per simulation; the same seed gives the same noise.
    """

    def __init__(self, noise_std: Sequence[float], quantization: Sequence[float],
                 seeds: Sequence[int]) -> None:
        self.noise_std = np.asarray(noise_std, dtype=float)[:, None]
        self.quantization = np.asarray(quantization, dtype=float)[:, None]
        self.seeds = tuple(int(s) for s in seeds)
        self._noisy = np.flatnonzero(self.noise_std[:, 0] > 0.0)
        self._step = np.where(self.quantization > 0.0, self.quantization, 1.0)
        self._quantized = bool(np.any(self.quantization > 0.0))
        self.reset()

    def reset(self) -> None:
        """Restart every simulation's noise stream."""
        self._rngs = [np.random.default_rng(self.seeds[i]) for i in self._noisy]
        self._noise: Vector | None = None
        self._used = _BLOCK

    def sample(self, s: Vector) -> Vector:
        """The sampled measurement of the sensor outputs s, (n, k)."""
        y = s.copy()
        if self._noisy.size:
            y[self._noisy] += self.noise_std[self._noisy] * self._next_noise(s.shape[1])
        if self._quantized:
            y = np.where(self.quantization > 0.0, self._step * np.round(y / self._step), y)
        return y

    def _next_noise(self, k: int) -> Vector:
        """The next standard-normal sample of every noisy simulation, (len(noisy), k)."""
        if self._noise is None or self._used == _BLOCK:
            self._noise = np.stack([rng.standard_normal((_BLOCK, k)) for rng in self._rngs])
            self._used = 0
        noise = self._noise[:, self._used]
        self._used += 1
        return noise
