"""Score estimates against the simulator's ground truth (pure; used by the demo and the tests).

Estimates and truth are matched by header stamp (nanoseconds): the velocity and friction
estimates exist for every joint sample, the truth for every wrench sample, and the simulator
stamps both from the same step, so every truth stamp has its estimate when nothing was lost.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

from needle_common.arrays import FloatArray

from ..bag import BagReader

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


def table(scores: Iterable[Score]) -> str:
    """The scores as a plain-text table."""
    lines = [f'{"estimate":<30} {"RMSE":>10} {"max error":>11} {"samples":>9}']
    for s in scores:
        lines.append(f'{s.label:<30} {s.rmse:>10.3f} {s.max_error:>11.3f} {s.samples:>9d}')
    return '\n'.join(lines)
