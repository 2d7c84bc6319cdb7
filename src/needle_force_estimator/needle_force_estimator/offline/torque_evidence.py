"""The torque channel of a spinning needle as evidence about the friction's scale (no rclpy).

With the needle spinning, the wrench's ``torque.z`` measures the shaft's friction alone: the
tangential friction times the radius (the symmetric tip carries none), also while the tip cuts,
where the axial force cannot tell the friction from the tip's load. The friction model predicts
that torque (``FrictionOutput.friction_torque``). The normal load on the shaft scales the
model's axial and tangential friction alike (``F = F_n (sigma0 z + sigma1 dz/dt + sigma2 u)``;
the bristle state does not depend on F_n), so the ratio of the measured to the predicted torque
is the ratio of the true to the model's friction, in both directions, to the extent that the
load's scale is what the model has wrong.

:class:`TorqueEvidence`, per wrench sample in stamp order:

- the torque channel's bias and noise from the samples where the model predicts no torque (out
  of contact or not spinning): their mean and standard deviation;
- the scale ``s``: least squares of ``torque - bias = s * predicted`` with a Gaussian prior
  ``s ~ N(1, torque_scale_std^2)`` and exponential forgetting of memory ``torque_memory``:
  ``s = (B / sd^2 + 1 / p^2) / (A / sd^2 + 1 / p^2)``, ``A = sum w predicted^2``,
  ``B = sum w predicted (torque - bias)``, ``sd`` the noise, ``p = torque_scale_std``;
- the corrected friction ``s * F`` and tip force ``T - (s - 1) F``.

Before the bias and noise are known (fewer than :data:`MIN_BIAS_SAMPLES` torque-free samples),
or with no torque predicted, ``s = 1``: the estimate is the friction model's, unchanged.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from ..core.cutting_batch import CuttingSeries
from ..core.friction_config import FrictionConfig

#: Torque-free samples needed before the channel's bias and noise are taken as known.
MIN_BIAS_SAMPLES = 20


class TorqueScaleRun(NamedTuple):
    """Per wrench sample: the friction scale and the corrected friction and tip force [N]."""

    scale: FloatArray
    friction_force: FloatArray
    cutting_force: FloatArray


class TorqueEvidence:
    """The friction scale from the measured against the predicted friction torque.

    Args:
        memory: Forgetting time [s] of the scale's evidence (> 0).
        scale_std: 1-sigma of the prior on the scale around 1 [-] (> 0).

    """

    def __init__(self, memory: float, scale_std: float) -> None:
        """No evidence yet: the scale is 1."""
        self.memory = memory
        self.scale_std = scale_std
        self._bias_n = 0
        self._bias_sum = 0.0
        self._bias_square = 0.0
        self._a = 0.0
        self._b = 0.0
        self._last = math.nan
        self.scale = 1.0

    @property
    def bias(self) -> float:
        """The torque channel's bias [N m] (0 until known)."""
        return self._bias_sum / self._bias_n if self._bias_n >= MIN_BIAS_SAMPLES else 0.0

    @property
    def noise(self) -> float:
        """The torque channel's noise 1-sigma [N m] (NaN until known)."""
        if self._bias_n < MIN_BIAS_SAMPLES:
            return math.nan
        mean = self._bias_sum / self._bias_n
        return math.sqrt(max(self._bias_square / self._bias_n - mean * mean, 0.0))

    def update(self, stamp: float, torque: float, predicted: float) -> float:
        """Take one wrench sample's measured and predicted torque [N m]; return the scale."""
        if not (math.isfinite(stamp) and math.isfinite(torque) and math.isfinite(predicted)):
            return self.scale
        if predicted == 0.0:
            self._bias_n += 1
            self._bias_sum += torque
            self._bias_square += torque * torque
            return self.scale
        decay = math.exp(-(stamp - self._last) / self.memory) \
            if math.isfinite(self._last) and stamp >= self._last else 1.0
        self._last = stamp
        self._a = decay * self._a + predicted * predicted
        self._b = decay * self._b + predicted * (torque - self.bias)
        noise = self.noise
        if not noise > 0.0:
            return self.scale
        prior = 1.0 / (self.scale_std * self.scale_std)
        variance = noise * noise
        self.scale = (self._b / variance + prior) / (self._a / variance + prior)
        return self.scale

    def run(self, stamps: FloatArray, torque: FloatArray, predicted: FloatArray,
            friction: FloatArray, cutting: FloatArray) -> TorqueScaleRun:
        """:meth:`update` over wrench samples, with the corrected friction and tip force.

        Args:
            stamps: Wrench stamps [s], in order.
            torque: Measured ``torque.z`` [N m].
            predicted: The friction model's torque at those stamps [N m].
            friction: The friction estimate at those stamps [N].
            cutting: The tip-force estimate at those stamps [N].

        """
        scale = np.array([self.update(float(t), float(m), float(p))
                          for t, m, p in zip(stamps, torque, predicted, strict=True)])
        corrected = scale * friction
        return TorqueScaleRun(scale, corrected, cutting - (corrected - friction))


def with_torque(config: FrictionConfig, friction_stamps: FloatArray, friction_torque: FloatArray,
                wrench_stamps: npt.ArrayLike, torque_z: npt.ArrayLike,
                cut: CuttingSeries) -> CuttingSeries:
    """The cutting outputs with the friction's scale from the torque channel applied.

    The predicted friction torque (per friction sample, at ``friction_stamps``) interpolated
    at the wrench stamps, as the cutting stage interpolates the friction, against
    ``torque.z``: :class:`TorqueEvidence` (``torque_memory``, ``torque_scale_std``), causal
    (each wrench sample's scale from the samples up to it).
    """
    if not friction_stamps.size:
        return cut
    t_wrench = np.asarray(wrench_stamps, dtype=np.float64)
    run = TorqueEvidence(config.torque_memory, config.torque_scale_std).run(
        t_wrench, np.asarray(torque_z, dtype=np.float64),
        np.interp(t_wrench, friction_stamps, friction_torque), cut.friction_force,
        cut.cutting_force)
    return cut._replace(
        friction_force=np.where(cut.valid, run.friction_force, cut.friction_force),
        cutting_force=np.where(cut.valid, run.cutting_force, cut.cutting_force))
