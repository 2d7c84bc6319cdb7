"""Score estimates against the simulator's ground truth, and check a run's F/T tare (pure).

One place for the scoring: ``process_bag``'s summary and ``metadata.yaml``
(:func:`assess_output`), ``benchmarks/accuracy.py`` (:func:`run_errors`) and the demo's table
(:func:`score`).

Estimates and truth are matched by header stamp (nanoseconds): the velocity and friction
estimates exist for every joint sample, the truth for every wrench sample, and the simulator
stamps both from the same step, so every truth stamp has its estimate when nothing was lost.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from needle_common.arrays import FloatArray

from ..bag import BagReader, read_wrench
from ..core.cutting import tare_line

PHASE_CUTTING = 2
#: CuttingForce / InsertionTruth phase values and names (needle_msgs' PHASE_* constants).
PHASES = ('outside', 'deforming', 'cutting', 'sliding', 'retracting', 'stopped')
#: The force on the tip (CuttingForce.cutting_force): cutting plus the deformation force
#: before a puncture, i.e. InsertionTruth's cutting_force + puncture_force.
TIP_TRUTH = ('cutting_force', 'puncture_force')

# (label, estimate topic, estimate field, truth field(s) summed, truth phase filter)
SCORES: tuple[tuple[str, str, str, str | tuple[str, ...], int | None], ...] = (
    ('velocity fast [mm/s]', 'velocity', 'velocity_fast', 'needle_velocity', None),
    ('velocity slow [mm/s]', 'velocity', 'velocity_slow', 'relative_velocity', None),
    ('friction [mN]', 'friction', 'force', 'friction_force', None),
    ('interaction [mN]', 'cutting_force', 'interaction_force', 'interaction_force', None),
    ('tip force, all [mN]', 'cutting_force', 'cutting_force', TIP_TRUTH, None),
    *((f'tip force, {name} [mN]', 'cutting_force', 'cutting_force', TIP_TRUTH, phase)
      for phase, name in enumerate(PHASES)),
)


def _truth_fields(truth_field: str | tuple[str, ...]) -> tuple[str, ...]:
    return (truth_field,) if isinstance(truth_field, str) else truth_field


SCALE = {'velocity': 1e3, 'friction': 1e3, 'cutting_force': 1e3}


class Score(NamedTuple):
    """Error of one estimate against the truth, in the label's units."""

    label: str
    rmse: float
    max_error: float
    samples: int


def columns(messages: Iterable[tuple[int, Any]], fields: Iterable[str]) -> dict[str, FloatArray]:
    """Stamp [ns] and the named fields of decoded messages as arrays (``stamp`` included)."""
    names = list(fields)
    rows = [(stamp, *(float(getattr(msg, name)) for name in names)) for stamp, msg in messages]
    table = np.array(rows, dtype=np.float64).reshape(-1, len(names) + 1)
    out = {name: table[:, i + 1] for i, name in enumerate(names)}
    out['stamp'] = table[:, 0].astype(np.int64)
    return out


def read_topics(bag: str, namespace: str = '/needle') -> dict[str, dict[str, FloatArray]]:
    """Decode the estimate and truth topics of a bag into column arrays (missing -> absent)."""
    wanted: dict[str, set[str]] = {'velocity': set(), 'friction': set(),
                                   'cutting_force': {'phase'}, 'sim/truth': {'phase'}}
    for _, topic, field, truth_field, _ in SCORES:
        wanted[topic].add(field)
        wanted['sim/truth'].update(_truth_fields(truth_field))
    ns = namespace.rstrip('/')
    out: dict[str, dict[str, FloatArray]] = {}
    with BagReader(bag) as reader:
        for short, fields in wanted.items():
            topic = f'{ns}/{short}'
            if topic not in reader.topics:
                continue
            decode = reader.decoder(reader.topics[topic].typename)
            decoded = ((m, decode(m.data)) for m in reader.messages([topic]))
            out[short] = columns(((msg.header.stamp.sec * 1_000_000_000
                                   + msg.header.stamp.nanosec, msg) for _, msg in decoded
                                  if msg is not None), sorted(fields))
    return out


def score(topics: Mapping[str, Mapping[str, FloatArray]]) -> list[Score]:
    """RMSE and max error of each estimate in :data:`SCORES` against the truth."""
    truth = topics.get('sim/truth')
    results = []
    for label, topic, field, truth_field, phase in SCORES:
        est = topics.get(topic)
        if truth is None or est is None or est['stamp'].size == 0:
            results.append(Score(label, math.nan, math.nan, 0))
            continue
        common, i_est, i_truth = np.intersect1d(est['stamp'], truth['stamp'],
                                                return_indices=True)
        true_value = sum(truth[name][i_truth] for name in _truth_fields(truth_field))
        error = est[field][i_est] - true_value
        if phase is not None:
            error = error[truth['phase'][i_truth] == phase]
        scale = SCALE[topic]
        if error.size == 0:
            results.append(Score(label, math.nan, math.nan, 0))
            continue
        results.append(Score(label, float(np.sqrt(np.mean(error ** 2))) * scale,
                             float(np.max(np.abs(error))) * scale, int(error.size)))
    return results


def peaks(topics: Mapping[str, Mapping[str, FloatArray]]) -> dict[str, float]:
    """The scale of each :data:`SCORES` row: the truth's largest magnitude, in its units.

    (Over the row's phase, like its score; NaN without truth or samples.)
    """
    truth = topics.get('sim/truth')
    out: dict[str, float] = {}
    for label, topic, _, truth_field, phase in SCORES:
        if truth is None or truth['stamp'].size == 0:
            out[label] = math.nan
            continue
        value = np.sum([truth[name] for name in _truth_fields(truth_field)], axis=0)
        if phase is not None:
            value = value[truth['phase'] == phase]
        out[label] = float(np.max(np.abs(value))) * SCALE[topic] if np.size(value) else math.nan
    return out


def table(scores: Iterable[Score]) -> str:
    """The scores as a plain-text table."""
    lines = [f'{"estimate":<30} {"RMSE":>10} {"max error":>11} {"samples":>9}']
    for s in scores:
        lines.append(f'{s.label:<30} {s.rmse:>10.3f} {s.max_error:>11.3f} {s.samples:>9d}')
    return '\n'.join(lines)


# --------------------------------------------------------------------------- a run's errors
#: The needle moves above this speed [m/s] (truth needle_velocity), for reversals and stops.
MOVING = 5e-4
#: The window after a reversal or a stop [s] whose largest tip-force error is the event peak.
EVENT_WINDOW = 0.5
#: The errors :func:`run_errors` gives [mN]: friction, the tip force over all samples and per
#: truth phase, the largest tip error after an event.
ERROR_KEYS = ('friction', 'tip all', 'tip in tissue', *(f'tip {name}' for name in PHASES),
              'event peak')


def rms(error: FloatArray) -> float:
    """RMS [mN] of the finite entries of an error [N] (NaN when none)."""
    finite = error[np.isfinite(error)]
    return float(np.sqrt(np.mean(finite ** 2))) * 1e3 if finite.size else math.nan


def event_times(stamps: FloatArray, needle_velocity: FloatArray) -> FloatArray:
    """Stamps [s] of reversals (the moving direction flips) and stops (moving -> still)."""
    state = np.where(needle_velocity > MOVING, 1, np.where(needle_velocity < -MOVING, -1, 0))
    events = []
    last_moving = 0
    for i in range(1, state.size):
        if state[i] != state[i - 1]:
            if state[i - 1] != 0 and state[i] == 0:
                events.append(stamps[i])  # stop
            elif state[i] != 0 and last_moving != 0 and state[i] != last_moving:
                events.append(stamps[i])  # reversal (through zero or straight)
        if state[i] != 0:
            last_moving = state[i]
    return np.array(events, dtype=np.float64)


def run_errors(truth: Mapping[str, FloatArray], cutting_force: FloatArray,
               friction_force: FloatArray, valid: FloatArray, *,
               friction_std: FloatArray | None = None,
               cutting_std: FloatArray | None = None) -> dict[str, float]:
    """Errors [mN] of one run's tip force and friction against the truth, row by row.

    Args:
        truth: InsertionTruth columns, one row per wrench sample: ``t_truth`` [s],
            ``needle_velocity``, ``friction_force``, ``cutting_force``, ``puncture_force``,
            ``phase``.
        cutting_force: The estimated tip force [N] per row (CuttingForce.cutting_force).
        friction_force: The friction [N] the tip force took per row.
        valid: Rows with an estimate.
        friction_std: The friction's 1-sigma [N] per row (None: no band scored).
        cutting_std: The tip force's 1-sigma [N] per row.

    Returns:
        RMSE [mN] of the friction (``'friction'``), the tip force (``'tip all'``, ``'tip in
        tissue'`` where the truth's tip is inside, ``'tip <phase>'`` per truth phase: NaN for a
        phase the run does not have), the largest tip
        error within :data:`EVENT_WINDOW` after a reversal or a stop (``'event peak'``) and the
        number of events (``'events'``); with the 1-sigma given, the share [%] of the
        rows with the shaft in contact (truth ``contact_length`` > 0) whose truth lies within
        2 sigma (``'cover fr'``, ``'cover tip'``).

    """
    ok = np.asarray(valid, dtype=bool)
    tip_truth = truth['cutting_force'] + truth['puncture_force']
    tip_error = np.where(ok, cutting_force - tip_truth, np.nan)
    out = {'friction': rms(np.where(ok, friction_force - truth['friction_force'], np.nan)),
           'tip all': rms(tip_error), 'tip in tissue': rms(tip_error[truth['phase'] != 0])}
    for code, name in enumerate(PHASES):
        mask = truth['phase'] == code
        out[f'tip {name}'] = rms(tip_error[mask]) if mask.any() else math.nan
    events = event_times(truth['t_truth'], truth['needle_velocity'])
    peak = 0.0
    for t_event in events:
        window = (truth['t_truth'] >= t_event) & (truth['t_truth'] <= t_event + EVENT_WINDOW)
        err = np.abs(tip_error[window])
        err = err[np.isfinite(err)]
        if err.size:
            peak = max(peak, float(err.max()))
    out['event peak'] = peak * 1e3
    out['events'] = float(events.size)
    if friction_std is not None and cutting_std is not None and 'contact_length' in truth:
        contact = ok & (np.asarray(truth['contact_length']) > 0.0)
        for key, error, std in (('cover fr', friction_force - truth['friction_force'],
                                 friction_std), ('cover tip', tip_error, cutting_std)):
            inside = np.abs(error[contact]) <= 2.0 * np.asarray(std)[contact]
            out[key] = 100.0 * float(np.mean(inside)) if inside.size else math.nan
    return out


def errors_line(errors: Mapping[str, float]) -> str:
    """``'friction 25.3 mN, tip force 24.4 mN (outside 2.7, ...)'`` (phases the run has)."""
    phases = ', '.join(f'{name} {errors[f"tip {name}"]:.1f}' for name in PHASES
                       if math.isfinite(errors[f'tip {name}']))
    return (f'friction {errors["friction"]:.1f} mN, tip force {errors["tip all"]:.1f} mN, '
            f'{errors["tip in tissue"]:.1f} mN in the tissue ({phases}), largest tip error '
            f'within {EVENT_WINDOW:g} s of a reversal or stop '
            f'{errors["event peak"]:.1f} mN')


# --------------------------------------------------------------------------- process_bag's check
#: metadata.yaml custom_data keys of :func:`assess_output`'s lines.
TARE_KEY = 'needle_force_estimator.tare'
TRUTH_KEY = 'needle_force_estimator.truth_rmse'


class Assessment(NamedTuple):
    """What :func:`assess_output` found in a processed bag.

    Attributes:
        tare: One line on the F/T tare at the first contact ('' when the tip never reached
            the tissue surface).
        tare_missed: True when the tare never completed before the contact (the sensor's
            offset is in every force).
        errors: :func:`run_errors` against ``sim/truth``, or None (no truth in the bag).
        truth_topic: The truth topic scored against ('' without one).

    """

    tare: str
    tare_missed: bool
    errors: dict[str, float] | None
    truth_topic: str = ''


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def assess_output(bag: str | Path, cutting_config: Any, *, wrench_topic: str = '/needle/wrench',
                  namespace: str = '/needle') -> Assessment:
    """Check a processed bag: the F/T tare at the first contact, the errors against the truth.

    The bias in use at a wrench sample is ``force.z - inertial_force - interaction_force``
    (CuttingForce); at the first sample with ``tip_depth >= 0`` it tells whether the tare ran.

    Args:
        bag: The output of ``process_bag`` (the input topics and the estimates).
        cutting_config: The cutting stage's config (``tare_samples``, ``entry_position``).
        wrench_topic: The wrench topic in the bag.
        namespace: The estimates' namespace (``NS/cutting_force``; the truth ``NS/sim/truth``,
            else ``/needle/sim/truth``).

    """
    ns = namespace.rstrip('/')
    fields = ('cutting_force', 'friction_force', 'interaction_force', 'inertial_force',
              'tip_depth')
    truth_fields = ('needle_velocity', 'friction_force', 'cutting_force', 'puncture_force',
                    'phase')
    with BagReader(str(bag)) as reader:
        t_wrench, force, _ = read_wrench(reader, wrench_topic)
        topic = f'{ns}/cutting_force'
        decode = reader.decoder(reader.topics[topic].typename)
        est = columns(((_stamp_ns(msg), msg) for msg in (
            decode(m.data) for m in reader.messages([topic])) if msg is not None), fields)
        truth = None
        # the simulator's truth is an input topic: under the estimates' namespace or /needle
        truth_topic = next((t for t in (f'{ns}/sim/truth', '/needle/sim/truth')
                            if t in reader.topics), '')
        if truth_topic:
            decode = reader.decoder(reader.topics[truth_topic].typename)
            truth = columns(((_stamp_ns(msg), msg) for msg in (
                decode(m.data) for m in reader.messages([truth_topic])) if msg is not None),
                truth_fields)
    wrench_ns = np.round(t_wrench * 1e9).astype(np.int64)
    inside = np.flatnonzero(est['tip_depth'] >= 0.0)
    bias = math.nan
    if inside.size:
        first = int(inside[0])
        at = np.searchsorted(wrench_ns, est['stamp'][first])
        if at < wrench_ns.size and wrench_ns[at] == est['stamp'][first]:
            bias = float(force[at, 2] - est['inertial_force'][first]
                         - est['interaction_force'][first])
    line, missed = tare_line(None, bias, cutting_config.tare_samples,
                             cutting_config.entry_position)
    errors = None
    if truth is not None and truth['stamp'].size:
        _, i_truth, i_est = np.intersect1d(truth['stamp'], est['stamp'], return_indices=True)
        rows = {name: truth[name][i_truth] for name in truth_fields}
        rows['t_truth'] = truth['stamp'][i_truth] * 1e-9
        errors = run_errors(rows, est['cutting_force'][i_est], est['friction_force'][i_est],
                            np.ones(i_est.size, dtype=bool))
    return Assessment(line, missed, errors, truth_topic if errors is not None else '')
