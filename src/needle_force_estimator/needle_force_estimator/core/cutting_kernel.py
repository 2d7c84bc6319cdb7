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


_COMPILED = compile_family(globals(), ('_block_sum', '_finish_tare', '_collect_tare',
                                       '_step', '_detect', '_cutting_kernel'))
KERNEL = _COMPILED['_cutting_kernel']


def warm_up() -> None:
    """Compile (or load from the cache) the kernel with a short run."""
    inputs = np.zeros((2, 8))
    inputs[:, 0] = (0.0, 0.005)
    KERNEL(inputs, np.zeros(2, dtype=np.bool_), np.ones(12), np.zeros(N_STATE), np.zeros(5),
           np.zeros((3, 4)), np.empty((2, 7)), np.empty((2, 5), dtype=np.int64), np.empty(2))
