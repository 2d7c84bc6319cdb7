"""Identify the friction models and the slow observer from recorded motion (002 sec. 4-5, 001).

Pure core of the ``identify`` tool (no rclpy), over recordings (:class:`~.recording.Recording`).

Fitting (math.md "Identification and scoring"): output error. The model's friction trajectory is
simulated from the measured motion with the existing friction core (:func:`friction.run`, the
nodes' own kernel, state z = 0 at the start of the recording) and
``scipy.optimize.least_squares`` minimises ``sum (F_f(t; theta) - F_int(t))^2`` over the scored
samples, under the physical bounds ``sigma0, mu_c > 0``, ``sigma1, sigma2, alpha >= 0``,
``mu_s >= mu_c`` (fitted as ``mu_c + (mu_s - mu_c)``) and ``lambda in [0.5, 5]``. Starting
values come from the data only (:func:`data_start`): a static Stribeck fit to the sliding samples
(mu_c, mu_s, alpha, sigma2), the pre-sliding displacement after each velocity reversal (sigma0)
and its duration (sigma1); further starts scatter that one by up to a factor 3 and spread
lambda over 002's set {0.5, 1.5, 2.5, 5}. Karnopp is the linear least-squares fit of 002
(:func:`friction.fit_karnopp`).

A spinning needle's ``torque.z`` is a second output (:mod:`.torque`: its bias fitted as a
piecewise-linear curve, each output's residual divided by its noise learnt from the fit).

Slow observer (001): a1s (critically damped, a2s = a1s^2/4) is chosen on a grid as the value whose
``v_s`` lets the lumped LuGre model (Model II) reproduce the measured friction best (lowest
RMSE). A loop that tissue motion has widened around the origin cannot be matched by a LuGre
model of the relative velocity, so this is 001's "loop centred on the origin" made a number.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares, nnls

from needle_common.arrays import BoolArray, FloatArray
from needle_common.params import ConfigError

from ..core import friction
from ..core.friction_config import FrictionConfig
from .recording import IdentificationError, Recording, with_slow_gain
from .torque import (
    NOISE_ROUNDS,
    NOISE_TOLERANCE,
    BiasProjection,
    objective,
    output_noise,
    spin_start,
)

__all__ = [
    'AT_ZERO',
    'DYNAMIC_MODELS',
    'FIT_MODELS',
    'Fit',
    'LAMBDA_BOUNDS',
    'LAMBDA_SET',
    'Layout',
    'MODEL_PARAMETERS',
    'NEAR_OPTIMUM',
    'SLIDING_FRACTION',
    'START_SCATTER',
    'STRONG_CORRELATION',
    'Segment',
    'TISSUE_PARAMETERS',
    'WIDE_SPREAD',
    'choose_slow_gain',
    'data_start',
    'fit_karnopp_model',
    'fit_model',
    'fits_tissue',
    'fitted_names',
    'model_config',
    'simulate',
    'simulate_outputs',
]


#: Fitted parameters of each model (node parameter names).
MODEL_PARAMETERS: dict[str, tuple[str, ...]] = {
    'I': ('sigma0', 'sigma2', 'mu_s', 'mu_c', 'alpha'),
    'II': ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha'),
    'III-A': ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha', 'lambda'),
    'III-B': ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha', 'lambda'),
    'karnopp': ('karnopp_coulomb', 'karnopp_viscous'),
}
#: Default fitting order; the first is the model the nodes' own section gets.
FIT_MODELS = ('III-B', 'III-A', 'II', 'I', 'karnopp')
DYNAMIC_MODELS = ('I', 'II', 'III-A', 'III-B')
#: 002's lambda set (section "Friction Identification Using an Artificial Phantom").
LAMBDA_SET = (0.5, 1.5, 2.5, 5.0)
LAMBDA_BOUNDS = (0.5, 5.0)
#: Samples with |v| >= this fraction of max |v| count as sliding for the static start.
SLIDING_FRACTION = 0.2
#: A start whose RMSE is within this fraction of the best start's is near-optimal: the spread of
#: the near-optimal starts' values shows how well the data determine each parameter.
NEAR_OPTIMUM = 0.05
#: A parameter is poorly determined when its near-optimal values span more than this factor
#: (unless they all stay below ``AT_ZERO`` times its largest starting value: a term the data
#: put at zero), or its correlation with another parameter at the optimum is beyond
#: ``STRONG_CORRELATION``.
WIDE_SPREAD = 2.0
AT_ZERO = 1e-3
STRONG_CORRELATION = 0.99
#: The tissue state's parameters, fitted with the suite's model (``bristle_drive:
#: displacement``) on top of the LuGre ones.
TISSUE_PARAMETERS = ('tissue_stiffness', 'tissue_damping')
#: Start scatter of the extra starts (factor up to 3 either way, 002's parameters spread less).
START_SCATTER = math.log(3.0)


def model_config(base: FrictionConfig, model: str, values: dict[str, float]) -> FrictionConfig:
    """The base friction config with ``model`` and the fitted values set (validated).

    Fitted tissue values (:data:`TISSUE_PARAMETERS`) declare the tissue ``kelvin_voigt``.
    """
    tissue = {'tissue': 'kelvin_voigt'} if set(TISSUE_PARAMETERS) & set(values) else {}
    params = {**base.to_parameters(), 'model': model, **tissue, **values}
    return FrictionConfig.from_parameters(params)


def simulate(recording: Recording, config: FrictionConfig) -> FloatArray:
    """The model's friction trajectory [N] over the recording (the nodes' kernel, z0 = 0).

    The displacement-driven model takes the encoder position too (its bristles and tissue
    state follow it); a spinning needle's recording the rotation (the 2-D bristle).
    """
    return simulate_outputs(recording, config)[0]


def simulate_outputs(recording: Recording, config: FrictionConfig
                     ) -> tuple[FloatArray, FloatArray]:
    """The model's axial friction [N] and friction torque [N m] over the recording."""
    position = recording.position if config.drive == 'displacement' else None
    run = friction.run(recording.stamps, recording.velocity, recording.contact_length, config,
                       position=position, rotation=recording.rotation)
    return run.force, run.friction_torque


def fits_tissue(model: str, base: FrictionConfig) -> bool:
    """Whether the fit of ``model`` includes the tissue state (:data:`TISSUE_PARAMETERS`).

    The suite's dynamic models do (displacement-driven bristles; not Model I or Karnopp),
    unless the base declares the tissue rigid (``tissue: rigid``).
    """
    return (base.drive == 'displacement' and model in ('II', 'III-A', 'III-B')
            and base.tissue != 'rigid')


def fitted_names(model: str, base: FrictionConfig) -> tuple[str, ...]:
    """The parameters a fit of ``model`` over ``base`` returns (node parameter names)."""
    tissue = TISSUE_PARAMETERS if fits_tissue(model, base) else ()
    return MODEL_PARAMETERS[model] + tissue


@dataclass(frozen=True)
class Fit:
    """One model fitted to a set of samples.

    Attributes:
        model: Model name.
        values: Fitted parameters (node names).
        rmse: RMSE [N] over the fitted samples.
        samples: Number of fitted samples.
        starts: Number of starts tried.
        evaluations: Model simulations used.
        spread: Per fitted parameter, (lowest, highest) value over the near-optimal starts
            (RMSE within :data:`NEAR_OPTIMUM` of the best; the best start alone: both equal).
        correlation: Per fitted parameter, (the other parameter, their correlation) of the
            strongest correlation at the optimum, from the Jacobian ``J`` of the residuals
            (``(J^T J)^-1`` normalised; parameters at a bound left out; empty when fewer than
            two are free).
        undetermined: The fitted parameters the data leave open: a near-optimal spread wider
            than :data:`WIDE_SPREAD` times, or a correlation beyond
            :data:`STRONG_CORRELATION` (the fit can move both with little change of the error).
        torque_rmse: RMSE [N m] of the torque output, its fitted bias removed (NaN: the
            force alone was fitted).
        noise: The outputs' noise scales (force [N], torque [N m]) the residuals were divided
            by (:mod:`.torque`); None: the force alone, unweighted.

    """

    model: str
    values: dict[str, float]
    rmse: float
    samples: int
    starts: int = 1
    evaluations: int = 0
    spread: dict[str, tuple[float, float]] = field(default_factory=dict)
    correlation: dict[str, tuple[str, float]] = field(default_factory=dict)
    undetermined: tuple[str, ...] = ()
    torque_rmse: float = math.nan
    noise: tuple[float, float] | None = None


def _undetermined(spread: dict[str, tuple[float, float]],
                  correlation: dict[str, tuple[str, float]],
                  scale: dict[str, float], at_bound: frozenset[str] = frozenset()
                  ) -> tuple[str, ...]:
    """:attr:`Fit.undetermined` from the spread, the correlations and the starts' scales.

    A parameter the optimum leaves at a bound is undetermined too: the bound places it there,
    not the data.
    """
    out = []
    for name, (low, high) in spread.items():
        wide = high > WIDE_SPREAD * low and high > AT_ZERO * scale[name]
        if (wide or name in at_bound
                or abs(correlation.get(name, ('', 0.0))[1]) > STRONG_CORRELATION):
            out.append(name)
    return tuple(out)


def _correlation(names: Sequence[str], jac: FloatArray, active: npt.NDArray[np.int64]
                 ) -> dict[str, tuple[str, float]]:
    """The strongest correlation of each free parameter at the optimum (see :class:`Fit`)."""
    free = np.flatnonzero(active == 0)
    if free.size < 2:
        return {}
    j = jac[:, free]
    norms = np.sqrt(np.sum(j * j, axis=0))
    if not np.all(np.isfinite(norms)) or np.any(norms == 0.0):
        return {}
    covariance = np.linalg.pinv((j / norms).T @ (j / norms))  # scale-free (J columns unit)
    d = np.sqrt(np.clip(np.diag(covariance), 1e-300, None))
    corr = covariance / np.outer(d, d)
    np.fill_diagonal(corr, 0.0)
    out = {}
    for k, i in enumerate(free.tolist()):
        other = int(np.argmax(np.abs(corr[k])))
        out[names[i]] = (names[int(free[other])], float(np.clip(corr[k, other], -1.0, 1.0)))
    return out


Segment = tuple[Recording, BoolArray]

# Internal parameter vector: sigma0, [sigma1], sigma2, mu_c, mu_s - mu_c, alpha, [lambda],
# [tissue_stiffness, tissue_damping]; a layout is (model, with the tissue state, with the
# Stribeck hump: without it mu_s = mu_c and alpha = 0 are not fitted).
Layout = tuple[str, bool, bool]


def _layout(layout: Layout) -> tuple[str, ...]:
    model, tissue, stribeck = layout
    names = ['sigma0'] + (['sigma1'] if model != 'I' else []) + ['sigma2', 'mu_c']
    if stribeck:
        names += ['dmu', 'alpha']
    if model in ('III-A', 'III-B'):
        names.append('lambda')
    if tissue:
        names.extend(TISSUE_PARAMETERS)
    return tuple(names)


_LOWER = {'sigma0': 1e-9, 'sigma1': 0.0, 'sigma2': 0.0, 'mu_c': 1e-9, 'dmu': 0.0, 'alpha': 0.0,
          'lambda': LAMBDA_BOUNDS[0], 'tissue_stiffness': 0.0, 'tissue_damping': 1e-6}
_UPPER = {'lambda': LAMBDA_BOUNDS[1]}


def _to_values(layout: Layout, x: FloatArray) -> dict[str, float]:
    named = dict(zip(_layout(layout), (float(v) for v in x), strict=True))
    named['mu_s'] = named['mu_c'] + named.pop('dmu', 0.0)
    named.setdefault('alpha', 0.0)
    return named


def _to_vector(layout: Layout, values: dict[str, float]) -> FloatArray:
    named = dict(values)
    named['dmu'] = max(named['mu_s'] - named['mu_c'], 0.0)
    return np.array([named[name] for name in _layout(layout)], dtype=np.float64)


def _clip(layout: Layout, x: FloatArray) -> FloatArray:
    names = _layout(layout)
    lower = np.array([_LOWER[n] for n in names])
    upper = np.array([_UPPER.get(n, np.inf) for n in names])
    span = np.where(np.isfinite(upper), upper - lower, 0.0)
    return np.clip(x, lower + 1e-9 * span, np.where(np.isfinite(upper), upper - 1e-9 * span,
                                                    np.inf))


def _stribeck_start(v: FloatArray, force: FloatArray) -> tuple[float, float, float, float]:
    """Static fit ``F = sign(v) (mu_c + dmu exp(-alpha |v|)) + sigma2 v`` to sliding samples.

    Linear in (mu_c, dmu, sigma2) for a given alpha: non-negative least squares on a grid of
    alpha = k / v_max, k in [0.1, 100]; returns (mu_c, dmu, alpha, sigma2).
    """
    v_max = float(np.max(np.abs(v)))
    sliding = np.abs(v) >= SLIDING_FRACTION * v_max
    vs, fs = v[sliding], force[sliding]
    sign = np.sign(vs)
    best: tuple[float, tuple[float, float, float, float]] | None = None
    for k in np.logspace(-1, 2, 31):
        alpha = float(k / v_max)
        design = np.column_stack([sign, sign * np.exp(-alpha * np.abs(vs)), vs])
        coef, residual = nnls(design, fs)
        if best is None or residual < best[0]:
            best = (residual, (float(coef[0]), float(coef[1]), alpha, float(coef[2])))
    assert best is not None
    mu_c, dmu, alpha, sigma2 = best[1]
    level = float(np.median(np.abs(fs)))
    return max(mu_c, 1e-3 * level), dmu, alpha, sigma2


def data_start(segments: Sequence[Segment], model: str,
               base: FrictionConfig | None = None) -> dict[str, float]:
    """Starting values from the data only (no preset, no default).

    - mu_c, mu_s, alpha, sigma2: static Stribeck fit to the sliding samples
      (|v| >= 0.2 max |v|), as 002 / math.md suggest.
    - sigma0: after each velocity reversal the bristles swing from one side to the other; with
      ``z`` relaxing exponentially in displacement (math.md, displacement form) the friction
      crosses zero after ``dx = g ln 2 / sigma0``, ``g`` ~ the friction level at the reversal,
      so ``sigma0 = |F_rev| ln 2 / dx`` (median over the reversals).
    - sigma1: ``sigma0 * tau / 2`` with ``tau`` the median time of that swing (the bristle
      damping acts over the pre-sliding transient).
    - lambda: 2.5, the middle of 002's set (the other starts take the rest of the set).
    - With ``base`` (the contact geometry), sigma0 and sigma1 are then refined on a coarse grid
      about those two values (factors 1/30..3 and tau factors 0.01..1) by the Model II error.
    - The tissue state (:func:`fits_tissue`): it is in series with the bristles, so the same
      reversal stiffness and swing time start it: ``tissue_stiffness = sigma0``,
      ``tissue_damping = sigma0 * tau`` (before the refinement).
    - A spinning needle's torque (:func:`.torque.spin_start`, with ``base``): mu_c, mu_s, alpha,
      sigma2 and sigma0 from the tangential friction instead (the median over the spinning
      recordings); the refinement then keeps that sigma0 and grids sigma1 alone.
    """
    v = np.concatenate([rec.velocity[mask] for rec, mask in segments])
    force = np.concatenate([rec.measured_friction[mask] for rec, mask in segments])
    mu_c, dmu, alpha, sigma2 = _stribeck_start(v, force)
    stiffness: list[float] = []
    swing: list[float] = []
    for rec, mask in segments:
        vel, fm, pos, t = rec.velocity, rec.measured_friction, rec.position, rec.stamps
        v_max = float(np.max(np.abs(vel[mask])))
        moving = np.flatnonzero(mask & (np.abs(vel) > 0.05 * v_max))
        if moving.size < 2:
            continue
        signs = np.sign(vel[moving])
        for j in np.flatnonzero(signs[1:] != signs[:-1]):
            i_rev, i_next = moving[j], moving[j + 1]
            new_sign = signs[j + 1]
            after = np.flatnonzero(np.sign(fm[i_rev:]) == new_sign)
            if after.size == 0:
                continue
            i_cross = i_rev + int(after[0])
            swing_path = pos[i_rev:i_cross + 1]  # from the turning point, not the last sample
            turn = float(swing_path.max() if new_sign < 0 else swing_path.min())
            dx = abs(float(pos[i_cross]) - turn)
            level = abs(float(fm[i_rev]))
            if dx > 0.0 and level > 0.0 and i_cross >= i_next - 1:
                stiffness.append(level * math.log(2.0) / dx)
                swing.append(float(t[i_cross] - t[i_rev]))
    stroke = float(np.ptp(np.concatenate([rec.position[mask] for rec, mask in segments])))
    level = float(np.max(np.abs(force)))
    sigma0 = float(np.median(stiffness)) if stiffness else level / (0.01 * max(stroke, 1e-6))
    tau = float(np.median(swing)) if swing else stroke / float(np.max(np.abs(v)))
    values = {'sigma0': sigma0, 'sigma1': sigma0 * tau / 2.0, 'sigma2': sigma2,
              'mu_s': mu_c + dmu, 'mu_c': mu_c, 'alpha': alpha, 'lambda': 2.5,
              'tissue_stiffness': sigma0, 'tissue_damping': sigma0 * tau}
    tissue = base is not None and fits_tissue(model, base)
    starts = [spin_start(rec.stamps, rec.velocity, rec.rotation, rec.torque_z, mask,
                         base.needle_radius) for rec, mask in segments
              if base is not None and rec.rotation is not None and rec.torque_z is not None]
    spun = [found for found in starts if found is not None]
    for name in ('mu_c', 'mu_s', 'alpha', 'sigma2', 'sigma0'):
        if any(name in found for found in spun):
            values[name] = float(np.median([found[name] for found in spun if name in found]))
    if spun and 'sigma0' in spun[0]:
        sigma0 = values['sigma0']
    if base is not None:
        # The bristle damping also swings the force (sigma1 dz/dt ~ 2 sigma1 v after a reversal),
        # so refine (sigma0, sigma1) on a coarse grid about those scales by the Model II error.
        measured = [rec.measured_friction[mask] for rec, mask in segments]
        best = math.inf
        for k0 in (1.0,) if spun else (1 / 30, 0.1, 0.3, 1.0, 3.0):
            for k1 in (0.01, 0.03, 0.1, 0.3, 1.0):
                trial = {**values, 'sigma0': sigma0 * k0, 'sigma1': sigma0 * k0 * tau * k1}
                config = model_config(base, 'II', {n: trial[n] for n in fitted_names('II', base)})
                cost = sum(float(np.sum((simulate(rec, config)[mask] - m) ** 2))
                           for (rec, mask), m in zip(segments, measured, strict=True))
                if cost < best:
                    best = cost
                    values.update(sigma0=trial['sigma0'], sigma1=trial['sigma1'])
    names = MODEL_PARAMETERS[model] + (TISSUE_PARAMETERS if tissue else ())
    return {name: values[name] for name in names}


def _starts(layout: Layout, first: dict[str, float], count: int, seed: int
            ) -> list[FloatArray]:
    """``count`` starts: the data start, then scattered copies with lambda over 002's set."""
    x0 = _to_vector(layout, first)
    rng = np.random.default_rng(seed)
    names = _layout(layout)
    out = [_clip(layout, x0)]
    for k in range(1, count):
        x = x0 * np.exp(rng.uniform(-START_SCATTER, START_SCATTER, x0.shape))
        if 'lambda' in names:
            x[names.index('lambda')] = LAMBDA_SET[k % len(LAMBDA_SET)]
        out.append(_clip(layout, x))
    return out


def fit_model(segments: Sequence[Segment], model: str, base: FrictionConfig, *,
              starts: Sequence[dict[str, float]] | None = None, n_starts: int = 4,
              start: dict[str, float] | None = None, stribeck: bool = True,
              seed: int = 0, max_nfev: int = 400,
              progress: Callable[[int], None] | None = None) -> Fit:
    """Fit one LuGre-family model (I, II, III-A, III-B) by output error.

    Args:
        segments: (recording, mask of scored samples) pairs; each recording is simulated from
            its start, residuals are taken where the mask is True.
        model: ``'I'``, ``'II'``, ``'III-A'`` or ``'III-B'``.
        base: Friction config giving everything that is not fitted (contact geometry, w, L_id).
        starts: Explicit starting values (default: :func:`data_start` and ``n_starts - 1``
            scattered copies).
        n_starts: Number of starts when ``starts`` is not given.
        start: The data start to scatter (default :func:`data_start`; any superset of the
            model's parameters, e.g. one computed for III-B, serves every model).
        stribeck: Fit the Stribeck hump (mu_s, alpha); False: ``mu_s = mu_c``, ``alpha = 0``
            (constant-speed runs cannot separate a hump from mu_c).
        seed: Seed of the scattered starts.
        max_nfev: Simulation budget per start.
        progress: Called with 1 after each start.

    Returns:
        The best fit over the starts. Segments of a spinning needle with ``torque_z`` add the
        torque output (:mod:`.torque`): the best start is then the one of the lowest
        :func:`.torque.objective`.

    """
    if model not in DYNAMIC_MODELS:
        raise ConfigError(f'model={model!r}: fit_model fits one of {", ".join(DYNAMIC_MODELS)}')
    measured = [rec.measured_friction[mask] for rec, mask in segments]
    n = sum(int(m.shape[0]) for m in measured)
    if n == 0:
        raise IdentificationError('no samples to fit')
    layout = (model, fits_tissue(model, base), stribeck)
    names = _layout(layout)
    lower = np.array([_LOWER[name] for name in names])
    upper = np.array([_UPPER.get(name, np.inf) for name in names])
    count = [0]
    # the torque output: per spinning segment its bias projection (None: the force alone)
    biases = [BiasProjection(rec.stamps, mask) if rec.torque_z is not None else None
              for rec, mask in segments]
    with_torque = any(b is not None for b in biases)
    noise = [1.0, 1.0]  # the outputs' noise scales [N], [N m] (with_torque)

    def outputs(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        count[0] += 1
        config = model_config(base, model, _to_values(layout, x))
        forces, torques = [], []
        for (rec, mask), m, bias in zip(segments, measured, biases, strict=True):
            force, torque = simulate_outputs(rec, config)
            forces.append(force[mask] - m)
            if bias is not None and rec.torque_z is not None:
                torques.append(bias.residual(torque[mask] - rec.torque_z[mask]))
        return np.concatenate(forces), np.concatenate(torques or [np.empty(0)])

    def residuals(x: FloatArray) -> FloatArray:
        if not with_torque:
            count[0] += 1
            config = model_config(base, model, _to_values(layout, x))
            return np.concatenate([simulate(rec, config)[mask] - m
                                   for (rec, mask), m in zip(segments, measured, strict=True)])
        force, torque = outputs(x)
        return np.concatenate([force / noise[0], torque / noise[1]])

    def solve(x0: FloatArray, scale: FloatArray) -> Any:
        options = {'bounds': (lower, upper), 'x_scale': scale, 'method': 'trf',
                   'max_nfev': max_nfev, 'xtol': 1e-10, 'ftol': 1e-12, 'gtol': 1e-10}
        if not with_torque:
            return least_squares(residuals, x0, **options)
        noise[:] = [output_noise(r) for r in outputs(x0)]
        for _ in range(NOISE_ROUNDS):  # refit with the noise the last fit leaves
            result = least_squares(residuals, x0, **options)
            force, torque = result.fun[:n] * noise[0], result.fun[n:] * noise[1]
            new = [output_noise(force), output_noise(torque)]
            settled = max(abs(a / b - 1.0) for a, b in zip(new, noise, strict=True))
            noise[:], x0 = new, result.x
            if settled < NOISE_TOLERANCE:
                break
        result.noise = tuple(noise)
        result.score = objective(force, torque)
        result.force_cost = 0.5 * float(np.sum(force * force))
        result.torque_rmse = output_noise(torque)
        return result

    if starts is not None:
        vectors = [_clip(layout, _to_vector(layout, s)) for s in starts]
    else:
        first = start or data_start(segments, 'III-B', base)
        vectors = _starts(layout, {name: first[name] for name in fitted_names(model, base)},
                          n_starts, seed)
    results = []
    for x0 in vectors:
        scale = np.where(np.abs(x0) > 0.0, np.abs(x0), 1.0)
        if 'dmu' in names:  # dmu may start at 0: scale it like mu_c
            scale[names.index('dmu')] = max(scale[names.index('dmu')], scale[names.index('mu_c')])
        if 'alpha' in names and x0[names.index('alpha')] == 0.0:
            scale[names.index('alpha')] = 1.0
        results.append(solve(x0, scale))
        if progress is not None:
            progress(1)
    if with_torque:  # the force's cost and the joint objective of each start
        best = min(results, key=lambda r: r.score)
        for r in results:
            r.cost = r.force_cost
    else:
        best = min(results, key=lambda r: r.cost)
    values = _to_values(layout, best.x)
    rmse = math.sqrt(2.0 * best.cost / n)
    near = [_to_values(layout, r.x) for r in results
            if math.sqrt(2.0 * r.cost / n) <= (1.0 + NEAR_OPTIMUM) * rmse
            and (not with_torque or r.torque_rmse <= (1.0 + NEAR_OPTIMUM) * best.torque_rmse)]
    # in the node's names: the internal vector holds dmu = mu_s - mu_c
    node_names = [('mu_s' if name == 'dmu' else name) for name in names]
    spread = {name: (min(v[name] for v in near), max(v[name] for v in near))
              for name in node_names}
    start_values = [_to_values(layout, x0) for x0 in vectors]
    largest = {name: max(abs(v[name]) for v in start_values) for name in node_names}
    active = np.asarray(best.active_mask)
    correlation = _correlation(node_names, np.asarray(best.jac, dtype=np.float64), active)
    at_bound = frozenset(node_names[i] for i in np.flatnonzero(active != 0))
    return Fit(model, values, rmse, n, len(vectors), count[0], spread, correlation,
               _undetermined(spread, correlation, largest, at_bound),
               best.torque_rmse if with_torque else math.nan,
               best.noise if with_torque else None)


def fit_karnopp_model(segments: Sequence[Segment]) -> Fit:
    """002's Karnopp benchmark ``F = C sign(v) + B v``, linear least squares (C >= 0)."""
    v = np.concatenate([rec.velocity[mask] for rec, mask in segments])
    force = np.concatenate([rec.measured_friction[mask] for rec, mask in segments])
    coulomb, viscous = friction.fit_karnopp(v, force)
    coulomb = max(coulomb, 0.0)
    residual = coulomb * np.sign(v) + viscous * v - force
    return Fit('karnopp', {'karnopp_coulomb': coulomb, 'karnopp_viscous': viscous},
               float(np.sqrt(np.mean(residual**2))), int(v.shape[0]))


# -------------------------------------------------------------------------- cycles, scores


def choose_slow_gain(recordings: Sequence[Recording], base: FrictionConfig, *,
                     grid: Sequence[float], max_nfev: int = 60,
                     progress: Callable[[int], None] | None = None
                     ) -> tuple[float, list[tuple[float, float]]]:
    """Pick a1s on ``grid`` by the Model II fit RMSE of the v_s it gives (see module doc).

    Returns:
        (best a1s, [(a1s, RMSE [N]) for the grid]).

    """
    table: list[tuple[float, float]] = []
    for a1s in grid:
        recs = [replace(with_slow_gain(rec, float(a1s)), velocity_source='slow')
                for rec in recordings]
        segments = [(rec, np.ones(rec.size, dtype=bool)) for rec in recs]
        fit = fit_model(segments, 'II', base, n_starts=1, max_nfev=max_nfev)
        table.append((float(a1s), fit.rmse))
        if progress is not None:
            progress(1)
    best = min(table, key=lambda row: row[1])[0]
    return best, table
