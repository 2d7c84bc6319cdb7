"""The torque channel in ``identify``: a spinning needle's ``torque.z`` as a second output.

With the needle spinning (the ``needle_rotation`` joint turning and ``needle_radius > 0``),
``torque.z`` measures the shaft's friction torque ``r F_t`` alone (a symmetric tip carries none),
plus the sensor's bias and noise (docs/models.md, "Identification with a spinning needle"):

- **Bias.** The F/T sensor's torque offset drifts (the simulated one as an Ornstein-Uhlenbeck
  process of 60 s; on the 0.2-1 mN m of a shaft's friction torque a few tens of uN m within a
  recording) and a calibration starts inside the tissue, so no tare before the contact exists.
  The bias is fitted with the model: a piecewise-linear curve with a knot every
  :data:`BIAS_INTERVAL`, linear in its knot values, so at every evaluation it is the least-squares
  bias of the residual and the torque residual is the part of ``model - measured`` the bias
  curve cannot take (:class:`BiasProjection`). A spin that reverses (000's oscillatory rotation)
  keeps the torque's own level apart from the bias.
- **Weights.** Each output's residual is divided by its noise, learnt from the data as the RMS of
  its residual at the optimum (the maximum-likelihood scale of a Gaussian error per output):
  the objective ``sum (r_F / s_F)^2 + sum (r_T / s_T)^2`` with ``s_F`` [N] and ``s_T`` [N m]
  re-estimated from the fit, refitted, until they change by less than :data:`NOISE_TOLERANCE`
  (:data:`NOISE_ROUNDS` at most): a stationary point of ``n_F ln s_F + n_T ln s_T``.
- **Start.** The fit's start comes from the torque too (:func:`spin_start`): the static
  tangential friction of the sliding samples, and sigma0 from the swing after each spin reversal
  (no tissue in series with the bristle tangentially: the tissue moves along the axis only).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.optimize import nnls

from needle_common.arrays import BoolArray, FloatArray

__all__ = [
    'BIAS_INTERVAL',
    'NOISE_ROUNDS',
    'NOISE_TOLERANCE',
    'SPIN_MIN_ANGLE',
    'BiasProjection',
    'bias_basis',
    'objective',
    'output_noise',
    'spin_start',
    'spinning_rotation',
]

#: The rotation joint counts as moving when it turns through more than this [rad] (a 12-bit
#: encoder's count is 1.5 mrad: far beyond its dither).
SPIN_MIN_ANGLE = 0.1
#: Knot spacing of the torque bias curve [s]: the bias of the simulated sensor moves ~40 uN m
#: in 10 s (its 69 uN m stationary std, 60 s correlation), the spin reverses every 0.5 s.
BIAS_INTERVAL = 5.0
#: Refits with re-estimated noise scales, at most, and the relative change that ends them.
NOISE_ROUNDS = 6
NOISE_TOLERANCE = 0.01


#: Samples whose tangential slip is at least this fraction of its peak count as sliding in
#: :func:`spin_start`; reversals are taken between samples beyond ``REVERSAL_FRACTION`` of it.
SLIDING_FRACTION = 0.2
REVERSAL_FRACTION = 0.05


def spinning_rotation(rotation: npt.ArrayLike | None, radius: float) -> FloatArray | None:
    """The rotation [rad] when the needle spins (moving joint, ``radius > 0``), else None."""
    if rotation is None or radius <= 0.0:
        return None
    values = np.asarray(rotation, dtype=np.float64)
    finite = values[np.isfinite(values)]
    if finite.size < 2 or float(np.ptp(finite)) <= SPIN_MIN_ANGLE:
        return None
    return values


def bias_basis(stamps: FloatArray, interval: float = BIAS_INTERVAL) -> FloatArray:
    """Piecewise-linear hat functions (n, k) with knots every ``interval`` from the first stamp.

    The last knot is at or after the last stamp; a column is 1 at its knot, 0 at the next ones.
    """
    t = np.asarray(stamps, dtype=np.float64)
    span = float(t[-1] - t[0]) if t.size else 0.0
    count = max(1, int(math.ceil(span / interval - 1e-9))) + 1
    knots = t[0] + interval * np.arange(count)
    return np.clip(1.0 - np.abs(t[:, None] - knots[None, :]) / interval, 0.0, None)


class BiasProjection:
    """The least-squares torque bias of a recording's scored samples, and what it leaves.

    Built once per (recording, mask): an orthonormal basis ``Q`` of the bias curves on the scored
    samples (:func:`bias_basis`, knots without a scored sample dropped).
    """

    def __init__(self, stamps: FloatArray, mask: BoolArray,
                 interval: float = BIAS_INTERVAL) -> None:
        """Basis on ``stamps[mask]``; the full basis kept to evaluate the bias everywhere."""
        self._full = bias_basis(stamps, interval)
        self._mask = np.asarray(mask, dtype=bool)
        used = self._full[self._mask]
        keep = np.flatnonzero(np.any(used > 0.0, axis=0))
        self._keep = keep
        self._q, _ = np.linalg.qr(used[:, keep])

    def residual(self, difference: FloatArray) -> FloatArray:
        """``difference`` (model - measured, on the scored samples) less its least-squares bias."""
        return difference - self._q @ (self._q.T @ difference)

    def bias(self, model: FloatArray, measured: FloatArray) -> FloatArray:
        """The fitted bias [N m] at every sample of the recording (to plot ``measured - bias``).

        Args:
            model: The model's torque at every sample.
            measured: ``torque.z`` at every sample.

        """
        basis = self._full[self._mask][:, self._keep]
        target = (measured - model)[self._mask]
        coef, *_ = np.linalg.lstsq(basis, target, rcond=None)
        return np.asarray(self._full[:, self._keep] @ coef, dtype=np.float64)


def output_noise(residual: FloatArray) -> float:
    """An output's noise scale: the RMS of its residual (floored above 0)."""
    rms = float(np.sqrt(np.mean(residual * residual))) if residual.size else 0.0
    return max(rms, 1e-300)


def objective(force_residual: FloatArray, torque_residual: FloatArray) -> float:
    """``n_F ln s_F + n_T ln s_T`` (the concentrated negative log-likelihood, up to constants)."""
    return (force_residual.size * math.log(output_noise(force_residual))
            + torque_residual.size * math.log(output_noise(torque_residual)))


def spin_start(stamps: FloatArray, velocity: FloatArray, rotation: FloatArray,
               torque_z: FloatArray, mask: BoolArray, radius: float
               ) -> dict[str, float] | None:
    """Starting values from the torque of one spinning recording (None: no sliding samples).

    - mu_c, mu_s, alpha, sigma2: the static vector friction ``F_t = (vt / |u|) (mu_c + dmu
      exp(-alpha |u|)) + sigma2 vt`` (``u = (v, vt)``, ``vt = r d(theta)/dt``, per unit load as
      the force's start) fitted to ``torque.z / r`` of the sliding samples (``|vt| >= 0.2`` of
      its peak) with the bias curve (:func:`bias_basis`, either sign): non-negative least
      squares on a grid of ``alpha = k / max |u|``, k in [0.1, 100].
    - sigma0: after each spin reversal the tangential bristle swings through zero after the
      slip ``ds = g ln 2 / sigma0`` (``g`` ~ the friction at the reversal):
      ``sigma0 = |F_t| ln 2 / ds``, the median over the reversals.
    - Without a hump in the static fit (its sliding samples miss the breakaway): mu_s from the
      breakaway, the median peak of ``|F_t| |u| / |vt|`` between reversals, ``alpha = 1 / |u|``
      at it.
    """
    t, v, theta, m = stamps[mask], velocity[mask], rotation[mask], np.asarray(mask, bool)
    if t.size < 3:
        return None
    vt = radius * np.gradient(theta, t)
    tangential = torque_z[m] / radius
    speed = np.hypot(v, vt)
    sliding = np.abs(vt) >= SLIDING_FRACTION * float(np.max(np.abs(vt)))
    if int(sliding.sum()) < 10:
        return None
    basis = bias_basis(t) / radius
    direction = vt / np.where(speed > 0.0, speed, 1.0)
    u_max = float(np.max(speed))
    fits: list[tuple[float, FloatArray, float]] = []
    for k in np.logspace(-1, 2, 31):
        alpha = float(k / u_max)
        design = np.column_stack([direction, direction * np.exp(-alpha * speed), vt, basis,
                                  -basis])
        coef, residual = nnls(design[sliding], tangential[sliding])
        fits.append((residual, coef, alpha))
    # the best fit with a Stribeck hump, if any has one: a start without (mu_s = mu_c) leaves
    # alpha without effect, and the fit does not leave it (xtol at the start)
    humped = [f for f in fits if f[1][1] > 0.0] or fits
    _, coef, alpha = min(humped, key=lambda f: f[0])
    bias = basis @ (coef[3:3 + basis.shape[1]] - coef[3 + basis.shape[1]:])
    friction = tangential - bias
    stiffness: list[float] = []
    peaks: list[tuple[float, float]] = []
    moving = np.flatnonzero(np.abs(vt) > REVERSAL_FRACTION * float(np.max(np.abs(vt))))
    signs = np.sign(vt[moving])
    slip = radius * theta
    turns = np.flatnonzero(signs[1:] != signs[:-1])
    for j, j_next in zip(turns, [*turns[1:].tolist(), None], strict=True):
        i_rev, new_sign = moving[j], signs[j + 1]
        if j_next is not None:  # the breakaway: the peak friction before the next reversal
            i_peak = i_rev + int(np.argmax(np.abs(friction[i_rev:moving[j_next]])))
            if direction[i_peak] != 0.0:  # g at the peak: F_t = g vt / |u|
                peaks.append((abs(float(friction[i_peak] / direction[i_peak])),
                              float(speed[i_peak])))
        after = np.flatnonzero(np.sign(friction[i_rev:]) == new_sign)
        if after.size == 0:
            continue
        i_cross = i_rev + int(after[0])
        path = slip[i_rev:i_cross + 1]
        turn = float(path.max() if new_sign < 0 else path.min())
        travel = abs(float(slip[i_cross]) - turn)
        level = abs(float(friction[i_rev]))
        if travel > 0.0 and level > 0.0:
            stiffness.append(level * math.log(2.0) / travel)
    level = float(np.median(np.abs(friction[sliding])))
    values = {'mu_c': max(float(coef[0]), 1e-3 * level), 'alpha': alpha,
              'sigma2': float(coef[2])}
    values['mu_s'] = values['mu_c'] + float(coef[1])
    if coef[1] <= 0.0 and peaks:
        breakaway = float(np.median([f for f, _ in peaks]))
        at = float(np.median([u for _, u in peaks]))
        if breakaway > values['mu_c'] and at > 0.0:
            values['mu_s'], values['alpha'] = breakaway, 1.0 / at
    if stiffness:
        values['sigma0'] = float(np.median(stiffness))
    return values
