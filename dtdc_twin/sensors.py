"""The sampling side of a sensor: additive noise and quantization, seeded."""

from __future__ import annotations

import numpy as np

from dtdc_twin.plant import Vector


class SampledSensor:
    """y = q·round((s + w)/q) with w ~ N(0, σ²) i.i.d. per channel and sample; q = 0 or
    σ = 0 switch the respective part off. The analog low-pass before sampling, if any, is the
    plant's (it acts in continuous time).

    Args:
      noise_std: σ, sensor units.
      quantization: q, sensor units.
      seed: seeds the noise generator; the same seed gives the same noise.
    """

    def __init__(self, noise_std: float, quantization: float, seed: int) -> None:
        self.noise_std = noise_std
        self.quantization = quantization
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def sample(self, s: Vector) -> Vector:
        y = s + self._rng.normal(0.0, self.noise_std, s.shape) if self.noise_std else s.copy()
        if self.quantization:
            y = self.quantization * np.round(y / self.quantization)
        return y
