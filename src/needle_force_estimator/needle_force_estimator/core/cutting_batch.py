"""The cutting estimator over whole arrays (offline): the live objects' code, sample by sample.

:func:`run` pushes the velocity/friction estimates into an
:class:`~.estimate_buffer.EstimateBuffer` as a live node would (every estimate up to
``t + max_wait`` before the wrench sample at ``t``) and steps :class:`~.cutting.CuttingEstimator`
(or its compiled kernel, bit for bit the same), so offline and live results are the same code.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from . import cutting_kernel as _ck
from .cutting import CuttingEstimator
from .cutting_config import CuttingConfig, CuttingError, CuttingOutput
from .estimate_buffer import (
    N_VALUES,
    EstimateBuffer,
    EstimateColumns,
    interpolated_estimates,
    pushed_estimates,
)

__all__ = ['CuttingSeries', 'EstimateSeries', 'estimates_at', 'run']


class CuttingSeries(NamedTuple):
    """Batch result of :func:`run`: one entry per wrench sample.

    Rows the estimator refused (``valid`` False) hold NaN floats, phase 0 and False flags.

    Attributes:
        cutting_force: F_c [N].
        interaction_force: F_int [N].
        inertial_force: m*a [N].
        friction_force: F_f [N].
        phase: Phase values (uint8).
        tip_depth: [m].
        max_depth: [m].
        puncture_detected: bool.
        puncture_count: uint32.
        estimate_age: [s].
        estimate_stale: bool.
        status: :class:`EstimateStatus` of the interpolated estimate (uint8).
        valid: False where the sample was refused (NaN input, missing estimate).
        friction_force_std: 1-sigma of ``friction_force`` [N] (NaN until the tissue bank,
            :mod:`.tissue_bank`, has run over the series).
        cutting_force_std: 1-sigma of ``cutting_force`` [N] (the same).

    """

    cutting_force: FloatArray
    interaction_force: FloatArray
    inertial_force: FloatArray
    friction_force: FloatArray
    phase: npt.NDArray[np.uint8]
    tip_depth: FloatArray
    max_depth: FloatArray
    puncture_detected: npt.NDArray[np.bool_]
    puncture_count: npt.NDArray[np.uint32]
    estimate_age: FloatArray
    estimate_stale: npt.NDArray[np.bool_]
    status: npt.NDArray[np.uint8]
    valid: npt.NDArray[np.bool_]
    friction_force_std: FloatArray
    cutting_force_std: FloatArray


class EstimateSeries(NamedTuple):
    """The velocity/friction estimates :func:`run` aligns to the wrench samples, shape (M,) each.

    Attributes:
        stamp: Estimate stamps [s].
        position: Insertion position [m].
        velocity_fast: v_f [m/s].
        velocity_slow: v_s [m/s].
        acceleration: a [m/s^2].
        friction_force: F_f [N].
        contact_length: L [m]; zeros when None.

    """

    stamp: npt.ArrayLike
    position: npt.ArrayLike
    velocity_fast: npt.ArrayLike
    velocity_slow: npt.ArrayLike
    acceleration: npt.ArrayLike
    friction_force: npt.ArrayLike
    contact_length: npt.ArrayLike | None = None


def run(config: CuttingConfig, wrench_stamp: npt.ArrayLike, force_z: npt.ArrayLike,
        estimates: EstimateSeries, *, estimator: CuttingEstimator | None = None
        ) -> CuttingSeries:
    """Run the cutting estimator over whole recordings (offline), with the live code path.

    Estimates are pushed into an :class:`EstimateBuffer` in stamp order; before each wrench
    sample at ``t`` every estimate stamped up to ``t + max_wait`` is pushed (those a live node
    would have waited for, with zero transport latency), then :meth:`EstimateBuffer.interpolate`
    (never WAIT offline) and :meth:`CuttingEstimator.update_estimate` are called.

    Args:
        config: Parameters.
        wrench_stamp: Wrench stamps [s], increasing, shape (N,).
        force_z: ``force.z`` [N], shape (N,).
        estimates: The velocity/friction estimates, in any stamp order.
        estimator: Estimator to run (its state carries over and is left at the end state, e.g.
            for ``entry_detected_position``); a new one from ``config`` when None.

    Returns:
        The outputs, one row per wrench sample.

    Raises:
        CuttingError: If array shapes disagree (a ValueError).

    """
    t_wrench = np.asarray(wrench_stamp, dtype=np.float64)
    f_wrench = np.asarray(force_z, dtype=np.float64)
    if t_wrench.shape != f_wrench.shape or t_wrench.ndim != 1:
        raise CuttingError(f'wrench_stamp {t_wrench.shape} and force_z {f_wrench.shape} differ')
    at_wrench = estimates_at(config, t_wrench, estimates)
    core = estimator if estimator is not None else CuttingEstimator(config)
    n = t_wrench.shape[0]
    out = CuttingSeries(
        cutting_force=np.full(n, np.nan),
        interaction_force=np.full(n, np.nan),
        inertial_force=np.full(n, np.nan),
        friction_force=np.full(n, np.nan),
        phase=np.zeros(n, dtype=np.uint8),
        tip_depth=np.full(n, np.nan),
        max_depth=np.full(n, np.nan),
        puncture_detected=np.zeros(n, dtype=np.bool_),
        puncture_count=np.zeros(n, dtype=np.uint32),
        estimate_age=np.full(n, np.nan),
        estimate_stale=np.zeros(n, dtype=np.bool_),
        status=np.zeros(n, dtype=np.uint8),
        valid=np.zeros(n, dtype=np.bool_),
        friction_force_std=np.full(n, np.nan),
        cutting_force_std=np.full(n, np.nan),
    )
    out.status[:] = at_wrench.status
    batch = core.update_many(t_wrench, f_wrench, at_wrench)
    if batch is not None:
        floats, ints = batch
        ok = ints[:, _ck._I_VALID] == 1
        out.valid[ok] = True
        for name, k in (('cutting_force', _ck._F_CUT), ('interaction_force', _ck._F_INTERACTION),
                        ('inertial_force', _ck._F_INERTIAL), ('friction_force', _ck._F_FRICTION),
                        ('tip_depth', _ck._F_DEPTH), ('max_depth', _ck._F_MAX_DEPTH),
                        ('estimate_age', _ck._F_AGE)):
            getattr(out, name)[ok] = floats[ok, k]
        for name, k in (('phase', _ck._I_PHASE), ('puncture_detected', _ck._I_DETECTED),
                        ('puncture_count', _ck._I_COUNT), ('estimate_stale', _ck._I_STALE)):
            getattr(out, name)[ok] = ints[ok, k]
        return out
    wrench_stamps = t_wrench.tolist()
    forces = f_wrench.tolist()
    update = core.update_estimate
    produced: list[int] = []
    results: list[CuttingOutput] = []
    for i, estimate in enumerate(at_wrench.estimates()):
        result = update(wrench_stamps[i], forces[i], estimate)
        if result is not None:
            produced.append(i)
            results.append(result)
    if produced:  # one assignment per column (the values cast as element-wise assignment does)
        out.valid[produced] = True
        for name, values in zip(CuttingOutput._fields, zip(*results, strict=True), strict=True):
            getattr(out, name)[produced] = values
    return out


def estimates_at(config: CuttingConfig, wrench_stamp: npt.ArrayLike, estimates: EstimateSeries
                 ) -> EstimateColumns:
    """The estimates at the wrench stamps as a live cutting stage reads them (see :func:`run`).

    Raises:
        CuttingError: If the estimate arrays differ in shape.

    """
    t_wrench = np.asarray(wrench_stamp, dtype=np.float64)
    t_est = np.asarray(estimates.stamp, dtype=np.float64)
    columns = [
        np.asarray(column, dtype=np.float64)
        for column in (estimates.position, estimates.velocity_fast, estimates.velocity_slow,
                       estimates.acceleration, estimates.friction_force)
    ]
    columns.append(
        np.zeros_like(t_est)
        if estimates.contact_length is None
        else np.asarray(estimates.contact_length, dtype=np.float64)
    )
    for column in columns:
        if column.shape != t_est.shape or t_est.ndim != 1:
            raise CuttingError(f'estimate arrays must all have shape {t_est.shape}')
    order = np.argsort(t_est, kind='stable')
    buffer = EstimateBuffer.from_config(config)
    at_wrench = interpolated_estimates(buffer, config.max_wait, t_wrench, t_est[order],
                                       np.stack([column[order] for column in columns], axis=1)
                                       if order.size else np.empty((0, N_VALUES)))
    if at_wrench is None:
        at_wrench = EstimateColumns.of(pushed_estimates(
            buffer, config.max_wait, t_wrench.tolist(), t_est[order], [c[order] for c in columns]))
    return at_wrench
