"""The cutting estimator's per-wrench-sample recurrence over arrays, compiled (offline batch path).

:meth:`cutting.CuttingEstimator.update` is the live (per-sample, Python) form; this is the same
recurrence, step for step and in the same float operations, over whole arrays for
:func:`cutting_batch.run`, compiled once per machine by numba and cached on disk (:mod:`.jit`). The
moving average sums as numpy's pairwise sum does (8 accumulators; windows up to
``MAX_SMOOTHING`` samples), so the values are bit for bit those of the live form
(``test_cutting_kernel``). The estimator's state goes in and comes back out through arrays:
``state`` (see ``_S_*``), the moving-average ring and the detector's monotonic queue of recent
(stamp, force, velocity, position).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from ..compiled.jit import compile_family
from .friction_kernels import MIN_CONTACT_LENGTH

#: Longest moving average the kernel sums as numpy does (its pairwise block); longer: Python.
MAX_SMOOTHING = 128

# state[] entries
(_S_LAST_STAMP, _S_BIAS, _S_BIAS_SAMPLES, _S_TARE_TARGET, _S_TARE_SUM, _S_TARE_COUNT,
 _S_MAX_DEPTH, _S_PUNCTURED, _S_COUNT, _S_SMOOTH_COUNT, _S_SMOOTH_NEXT, _S_ARMED, _S_TROUGH,
 _S_PEAK, _S_ONSET, _S_ENTRY, _S_RECENT_HEAD, _S_RECENT_LENGTH,
 _S_STEP_T2, _S_STEP_F2, _S_STEP_T1, _S_STEP_F1, _S_STEP_LAST, _S_LAST_TIP) = range(24)
N_STATE = 24
# params[] entries
(_P_MASS, _P_ENTRY_POSITION, _P_TARE_MAX_VELOCITY, _P_TARE_MAX_FORCE, _P_STOP_VELOCITY,
 _P_TRACK_TOLERANCE, _P_MIN_FORCE, _P_DROP, _P_WINDOW, _P_SPEED_RATIO, _P_ONSET,
 _P_STEP) = range(12)
# out_f[] columns and out_i[] columns
_F_CUT, _F_INTERACTION, _F_INERTIAL, _F_FRICTION, _F_DEPTH, _F_MAX_DEPTH, _F_AGE = range(7)
_I_PHASE, _I_DETECTED, _I_COUNT, _I_STALE, _I_VALID = range(5)


def _block_sum(values: FloatArray, n: int) -> float:
    # numpy's pairwise sum of values[:n] for n <= 128 (one block: 8 accumulators)
    if n < 8:
        res = 0.0
        for i in range(n):
            res += values[i]
        return res
    r = values[:8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += values[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += values[i]
        i += 1
    return res


def _finish_tare(state: FloatArray) -> None:
    state[_S_BIAS] = state[_S_TARE_SUM] / state[_S_TARE_COUNT]
    state[_S_BIAS_SAMPLES] = state[_S_TARE_COUNT]
    state[_S_TARE_TARGET] = 0.0
    state[_S_TARE_SUM] = 0.0
    state[_S_TARE_COUNT] = 0.0


def _collect_tare(state: FloatArray, params: FloatArray, force_z: float, tip_depth: float,
                  velocity: float, stale: bool) -> None:
    if tip_depth >= 0.0:
        if state[_S_TARE_COUNT] > 0.0:  # entered the tissue before the tare was complete
            _finish_tare(state)
        return
    if stale or abs(velocity) > params[_P_TARE_MAX_VELOCITY]:
        return
    if state[_S_TARE_COUNT] != 0.0 and abs(
            force_z - state[_S_TARE_SUM] / state[_S_TARE_COUNT]) > params[_P_TARE_MAX_FORCE]:
        state[_S_TARE_SUM] = 0.0
        state[_S_TARE_COUNT] = 0.0
    state[_S_TARE_SUM] += force_z
    state[_S_TARE_COUNT] += 1.0
    if state[_S_TARE_COUNT] >= state[_S_TARE_TARGET]:
        _finish_tare(state)


def _step(state: FloatArray, params: FloatArray, stamp: float, unbiased: float) -> float:
    # CuttingEstimator._step: the departure from the line through the last two samples (NaN
    # after a departure of at least puncture_step: its echo)
    t2 = state[_S_STEP_T2]
    f2 = state[_S_STEP_F2]
    t1 = state[_S_STEP_T1]
    f1 = state[_S_STEP_F1]
    previous = state[_S_STEP_LAST]
    departure = math.nan  # fewer than two samples known
    if t1 > t2:
        departure = unbiased - (f1 + (f1 - f2) * (stamp - t1) / (t1 - t2))
    state[_S_STEP_T2] = t1
    state[_S_STEP_F2] = f1
    state[_S_STEP_T1] = stamp
    state[_S_STEP_F1] = unbiased
    state[_S_STEP_LAST] = departure
    if abs(previous) >= params[_P_STEP]:
        return math.nan
    return departure


def _detect(state: FloatArray, params: FloatArray, recent: FloatArray, stamp: float,
            force: float, position: float, velocity: float, armed: bool, step: float
            ) -> tuple[float, bool]:
    # The rise-then-drop (or, for the first puncture, rise-then-step) detector
    # (CuttingEstimator._detect); recent is a ring of rows (stamp, force, velocity, position).
    # Returns the puncture position (at the recent maximum for a drop, the sample's for a
    # step), or NaN when there is none, and whether the step rule alone found it.
    cap = recent.shape[0]
    if not armed:
        if state[_S_ARMED] != 0.0:
            state[_S_ARMED] = 0.0
            if not math.isnan(state[_S_ENTRY]):  # before the first puncture the rise is kept
                state[_S_TROUGH] = math.inf
                state[_S_PEAK] = -math.inf
                state[_S_ONSET] = math.nan
            state[_S_RECENT_LENGTH] = 0.0
        return math.nan, False
    if state[_S_ARMED] == 0.0:
        state[_S_ARMED] = 1.0
        if math.isinf(state[_S_TROUGH]):
            state[_S_TROUGH] = force
            state[_S_PEAK] = force
            state[_S_ONSET] = position
    head = int(state[_S_RECENT_HEAD])
    length = int(state[_S_RECENT_LENGTH])
    while length > 0 and recent[(head + length - 1) % cap, 1] <= force:
        length -= 1
    row = (head + length) % cap
    recent[row, 0] = stamp
    recent[row, 1] = force
    recent[row, 2] = velocity
    recent[row, 3] = position
    length += 1
    while recent[head, 0] < stamp - params[_P_WINDOW]:
        head = (head + 1) % cap
        length -= 1
    risen = state[_S_PEAK] - state[_S_TROUGH] >= params[_P_MIN_FORCE]
    if force < state[_S_TROUGH]:
        state[_S_TROUGH] = force
        state[_S_PEAK] = force
    elif force > state[_S_PEAK]:
        state[_S_PEAK] = force
    if force - state[_S_TROUGH] <= params[_P_ONSET] * params[_P_MIN_FORCE]:
        state[_S_ONSET] = position
    recent_max = recent[head, 1]
    speed_at_max = recent[head, 2]
    position_at_max = recent[head, 3]
    hit = math.nan
    by_step = False
    dropped = recent_max - force >= params[_P_DROP]
    stepped = (params[_P_STEP] > 0.0 and math.isnan(state[_S_ENTRY])
               and risen and abs(step) >= params[_P_STEP])
    # the needle still advances: at that speed now, and it has covered that share of the way
    # since the maximum (a lagging velocity estimate still says "advancing" as the needle stops)
    advanced = position - position_at_max >= (
        params[_P_SPEED_RATIO] * speed_at_max * (stamp - recent[head, 0]))
    if (state[_S_PEAK] - state[_S_TROUGH] >= params[_P_MIN_FORCE]
            and (dropped or stepped)
            and velocity >= params[_P_SPEED_RATIO] * speed_at_max and advanced):
        hit = position_at_max if dropped else position
        by_step = not dropped
        if math.isnan(state[_S_ENTRY]):
            state[_S_ENTRY] = state[_S_ONSET]
        state[_S_TROUGH] = force
        state[_S_PEAK] = force
        head = 0
        length = 1
        recent[0, 0] = stamp
        recent[0, 1] = force
        recent[0, 2] = velocity
        recent[0, 3] = position
    state[_S_RECENT_HEAD] = float(head)
    state[_S_RECENT_LENGTH] = float(length)
    return hit, by_step


def _cutting_kernel(inputs: FloatArray, stale: npt.NDArray[np.bool_], params: FloatArray,
                    state: FloatArray, smoothing: FloatArray, recent: FloatArray,
                    out_f: FloatArray, out_i: npt.NDArray[np.int64],
                    punctures: FloatArray) -> int:
    # inputs (n, 8): stamp, force_z, position, velocity, acceleration, friction, age, contact
    # length. Returns the number of punctures (their positions in punctures[:count]).
    size = smoothing.shape[0]
    found = 0
    for i in range(inputs.shape[0]):
        stamp = inputs[i, 0]
        force_z = inputs[i, 1]
        position = inputs[i, 2]
        velocity = inputs[i, 3]
        acceleration = inputs[i, 4]
        friction = inputs[i, 5]
        out_i[i, _I_VALID] = 0
        if not (math.isfinite(stamp) and math.isfinite(force_z) and math.isfinite(position)
                and math.isfinite(velocity) and math.isfinite(acceleration)
                and math.isfinite(friction)) or stamp <= state[_S_LAST_STAMP]:
            continue
        state[_S_LAST_STAMP] = stamp
        tip_depth = position - params[_P_ENTRY_POSITION]
        if state[_S_TARE_TARGET] > 0.0:
            _collect_tare(state, params, force_z, tip_depth, velocity, stale[i])
        inertial_force = params[_P_MASS] * acceleration
        bias = state[_S_BIAS]
        if state[_S_BIAS_SAMPLES] == 0.0 and state[_S_TARE_COUNT] > 0.0:
            bias = state[_S_TARE_SUM] / state[_S_TARE_COUNT]  # the first tare, collecting
        interaction_force = (force_z - bias) - inertial_force
        cutting_force = interaction_force - friction
        advancing = velocity > params[_P_STOP_VELOCITY]
        uncut = tip_depth >= state[_S_MAX_DEPTH] - params[_P_TRACK_TOLERANCE]
        punctured = state[_S_PUNCTURED] != 0.0
        armed = tip_depth >= 0.0 and advancing and (uncut or not punctured)
        nxt = int(state[_S_SMOOTH_NEXT])
        smoothing[nxt] = interaction_force
        state[_S_SMOOTH_NEXT] = float((nxt + 1) % size)
        count = min(int(state[_S_SMOOTH_COUNT]) + 1, size)
        state[_S_SMOOTH_COUNT] = float(count)
        smoothed = _block_sum(smoothing, count) / count
        step = _step(state, params, stamp, force_z - inertial_force)
        hit, by_step = _detect(state, params, recent, stamp, smoothed, position, velocity, armed,
                               step)
        detected = not math.isnan(hit)
        if detected:
            punctures[found] = hit
            found += 1
            state[_S_COUNT] += 1.0
            state[_S_PUNCTURED] = 1.0
            punctured = True
            if (by_step and inputs[i, 7] <= MIN_CONTACT_LENGTH
                    and cutting_force > state[_S_LAST_TIP]):
                cutting_force = state[_S_LAST_TIP]  # the rupture's sample (CuttingEstimator)
                friction = interaction_force - cutting_force
        state[_S_LAST_TIP] = cutting_force
        if tip_depth < 0.0:
            phase = 0  # OUTSIDE
        elif not punctured:
            phase = 1  # DEFORMING
        elif velocity < -params[_P_STOP_VELOCITY]:
            phase = 4  # RETRACTING
        elif not advancing:
            phase = 5  # STOPPED
        elif uncut:
            phase = 2  # CUTTING
        else:
            phase = 3  # SLIDING
        if tip_depth > state[_S_MAX_DEPTH]:
            state[_S_MAX_DEPTH] = tip_depth
        out_f[i, _F_CUT] = cutting_force
        out_f[i, _F_INTERACTION] = interaction_force
        out_f[i, _F_INERTIAL] = inertial_force
        out_f[i, _F_FRICTION] = friction
        out_f[i, _F_DEPTH] = tip_depth
        out_f[i, _F_MAX_DEPTH] = state[_S_MAX_DEPTH]
        out_f[i, _F_AGE] = inputs[i, 6]
        out_i[i, _I_PHASE] = phase
        out_i[i, _I_DETECTED] = 1 if detected else 0
        out_i[i, _I_COUNT] = int(state[_S_COUNT])
        out_i[i, _I_STALE] = 1 if stale[i] else 0
        out_i[i, _I_VALID] = 1
    return found


# --------------------------------------------------------------------------- the tissue bank
# The recursion of :class:`.tissue_bank.TissueBank` (docs/models.md, "The tissue bank") over a
# piece of wrench samples, one sample at a time: a live sample is a piece of one, a recording
# one piece. samples (n, 7): stamp, interaction force, tip depth, max depth, valid, stale, the
# noise learnt [N]; forces (H, n) each hypothesis's friction (the papers' first); params:
# memory [s] (0: none), floor [N], a0, tip_free_margin, thickness, track_tolerance;
# state: _B_*; hyp (H, 5): _H_*; out (n, 3) mean friction, its 1-sigma, the tip force's.
_B_STARTED, _B_STAMP, _B_CLOCK, _B_FREE_COUNT, _B_EFFECTIVE, _B_SAMPLES, _B_FREE = range(7)
N_BANK_STATE = 7
_H_FREE_SUM, _H_CENSORED, _H_VARIANCE, _H_REFERENCE, _H_SQUARES = range(5)
N_BANK_HYPOTHESIS = 5
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def log_ndtr(x: float) -> float:
    """``log Phi(x)``, the standard normal CDF's log, to rounding in both tails."""
    if x > 0.0:
        return math.log1p(-0.5 * math.erfc(x / math.sqrt(2.0)))
    if x > -37.0:
        return math.log(0.5 * math.erfc(-x / math.sqrt(2.0)))
    y = 1.0 / (x * x)  # the asymptotic series (its next term is below 1e-12 here)
    return (-0.5 * x * x - math.log(-x) - _LOG_SQRT_2PI
            + math.log1p(y * (-1.0 + y * (3.0 + y * (-15.0 + y * 105.0)))))


def _bank_kernel(samples: FloatArray, forces: FloatArray, log_prior: FloatArray,
                 params: FloatArray, state: FloatArray, hyp: FloatArray, evidence: FloatArray,
                 weights: FloatArray, out: FloatArray) -> None:
    memory, floor, a0 = params[0], params[1], params[2]
    margin, thickness, tolerance = params[3], params[4], params[5]
    rows = forces.shape[0]
    residual = np.empty(rows)
    for k in range(samples.shape[0]):
        stamp, depth, deepest_depth = samples[k, 0], samples[k, 2], samples[k, 3]
        noise = samples[k, 6]
        touching, finite = False, True
        for h in range(rows):
            residual[h] = samples[k, 1] - forces[h, k]
            touching = touching or forces[h, k] != 0.0
            finite = finite and math.isfinite(residual[h])
        scored = samples[k, 4] != 0.0 and samples[k, 5] == 0.0 and touching and finite
        through = thickness > 0.0 and depth > thickness + tolerance
        free = scored and (depth < deepest_depth - margin or through)
        bounded = scored and not free
        backing = bounded and depth < deepest_depth - tolerance
        for h in range(rows):
            backing = backing and math.isfinite(hyp[h, _H_REFERENCE])
        started = state[_B_STARTED] != 0.0
        step = stamp - state[_B_STAMP] if started else 0.0
        decay = 1.0
        if free:
            if memory > 0.0 and started:
                decay = math.exp(-step / memory)
            state[_B_CLOCK] += step
        b0 = a0 * (floor * floor + noise * noise)
        scale = math.inf
        for h in range(rows):
            scale = min(scale, hyp[h, _H_VARIANCE] if started else b0 / a0)
        scale = math.sqrt(scale)
        state[_B_FREE_COUNT] = decay * state[_B_FREE_COUNT] + (1.0 if free else 0.0)
        state[_B_EFFECTIVE] = decay * state[_B_EFFECTIVE] + (1.0 if scored else 0.0)
        shape = a0 + 0.5 * state[_B_FREE_COUNT]
        top = -math.inf
        for h in range(rows):
            square = residual[h] * residual[h] if free else 0.0
            hyp[h, _H_FREE_SUM] = decay * hyp[h, _H_FREE_SUM] + square
            hyp[h, _H_SQUARES] += square
            term = 0.0
            if bounded:
                term = log_ndtr(residual[h] / scale)
                if backing:
                    term += log_ndtr((max(hyp[h, _H_REFERENCE], 0.0) - residual[h]) / scale)
            hyp[h, _H_CENSORED] = decay * hyp[h, _H_CENSORED] + term
            rate = b0 + 0.5 * hyp[h, _H_FREE_SUM]
            hyp[h, _H_VARIANCE] = rate / shape
            evidence[h, k] = hyp[h, _H_CENSORED] - shape * math.log(rate)
            top = max(top, log_prior[h] + evidence[h, k])
        if bounded and depth >= deepest_depth:
            for h in range(rows):
                hyp[h, _H_REFERENCE] = residual[h]
        total, mean, finite_forces = 0.0, 0.0, True
        for h in range(rows):
            weights[h, k] = math.exp(log_prior[h] + evidence[h, k] - top)
            total += weights[h, k]
        for h in range(rows):
            weights[h, k] /= total
            finite_forces = finite_forces and math.isfinite(forces[h, k])
            if math.isfinite(forces[h, k]):
                mean += weights[h, k] * forces[h, k]
        spread, learnt, touching = 0.0, 0.0, False
        for h in range(rows):
            safe = forces[h, k] if finite_forces else 0.0
            centre = mean if finite_forces else 0.0
            spread += weights[h, k] * (safe - centre) ** 2
            learnt += weights[h, k] * hyp[h, _H_VARIANCE]
            touching = touching or safe != 0.0
        # the tip force's error where it is free is the friction's and the noise: the
        # friction's own is what the learnt variance holds beyond the noise (not below the floor)
        variance = spread + max(learnt - noise * noise, floor * floor) if touching else 0.0
        out[k, 0] = mean if finite_forces else math.nan
        out[k, 1] = math.sqrt(variance)
        out[k, 2] = math.sqrt(variance + noise * noise)
        state[_B_SAMPLES] += 1.0 if scored else 0.0
        state[_B_FREE] += 1.0 if free else 0.0
        state[_B_STAMP] = stamp
        state[_B_STARTED] = 1.0


_COMPILED = compile_family(globals(), ('_block_sum', '_finish_tare', '_collect_tare',
                                       '_step', '_detect', '_cutting_kernel', 'log_ndtr',
                                       '_bank_kernel'))
KERNEL = _COMPILED['_cutting_kernel']
#: The tissue bank's recursion over a piece, compiled (see :func:`_bank_kernel`).
BANK_KERNEL = _COMPILED['_bank_kernel']


def warm_up() -> None:
    """Compile (or load from the cache) the kernel with a short run."""
    inputs = np.zeros((2, 8))
    inputs[:, 0] = (0.0, 0.005)
    KERNEL(inputs, np.zeros(2, dtype=np.bool_), np.ones(12), np.zeros(N_STATE), np.zeros(5),
           np.zeros((3, 4)), np.empty((2, 7)), np.empty((2, 5), dtype=np.int64), np.empty(2))
    BANK_KERNEL(np.ones((2, 7)), np.ones((2, 2)), np.zeros(2), np.ones(6),
                np.zeros(N_BANK_STATE), np.zeros((2, N_BANK_HYPOTHESIS)), np.empty((2, 2)),
                np.empty((2, 2)), np.empty((2, 3)))
