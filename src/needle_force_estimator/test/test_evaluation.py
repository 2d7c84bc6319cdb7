"""The one scoring against the simulator's truth (offline.evaluation, pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from needle_force_estimator.offline import evaluation


def _truth(n: int = 400) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.005
    phase = np.where(t < 0.5, 0, np.where(t < 1.5, 2, 5))  # outside, cutting, stopped
    velocity = np.where(phase == 2, 0.01, 0.0)
    return {'t_truth': t, 'needle_velocity': velocity, 'phase': phase.astype(float),
            'friction_force': np.where(phase == 0, 0.0, 0.3),
            'cutting_force': np.where(phase == 2, 0.5, 0.0), 'puncture_force': np.zeros(n)}


def test_run_errors_per_phase_and_after_events() -> None:
    truth = _truth()
    tip = truth['cutting_force'] + np.where(truth['phase'] == 5, 0.02, 0.0)  # 20 mN off, stopped
    friction = truth['friction_force'] + 0.01  # 10 mN off everywhere
    valid = np.ones(tip.size, dtype=bool)
    errors = evaluation.run_errors(truth, tip, friction, valid)
    assert errors['friction'] == pytest.approx(10.0)
    assert errors['tip outside'] == 0.0 and errors['tip cutting'] == 0.0
    assert errors['tip stopped'] == pytest.approx(20.0)
    assert errors['tip in tissue'] == pytest.approx(20.0 * math.sqrt(100 / 300))
    assert math.isnan(errors['tip sliding'])
    assert errors['events'] == 1.0 and errors['event peak'] == pytest.approx(20.0)
    assert 'tip force' in evaluation.errors_line(errors)
    # rows without an estimate do not count
    valid[:100] = False
    assert math.isnan(evaluation.run_errors(truth, tip, friction, valid)['tip outside'])


def test_peaks_give_each_row_its_scale() -> None:
    truth = _truth()
    topics = {'sim/truth': {**truth, 'stamp': np.arange(truth['phase'].size),
                            'interaction_force': truth['friction_force'],
                            'relative_velocity': truth['needle_velocity']}}
    peaks = evaluation.peaks(topics)
    assert peaks['friction [mN]'] == pytest.approx(300.0)
    assert peaks['tip force, cutting [mN]'] == pytest.approx(500.0)
    assert math.isnan(peaks['tip force, sliding [mN]'])
    assert math.isnan(evaluation.peaks({})['friction [mN]'])
