"""Bad streams, each with its documented rule: saturated wrench, stamps back/repeated/jumping."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from needle_common.params import ConfigError

try:
    import needle_force_estimator  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from needle_force_estimator.core.cutting_config import (  # noqa: E402
    CuttingConfig,
    drop_saturated,
    saturated,
)
from needle_force_estimator.core.friction_config import FrictionConfig  # noqa: E402
from needle_force_estimator.core.observer import VelocityObserver  # noqa: E402
from needle_force_estimator.core.observer_config import ObserverConfig  # noqa: E402
from needle_force_estimator.core.pipeline import EstimatorPipeline  # noqa: E402
from needle_force_estimator.offline import whole_bag as offline  # noqa: E402
from needle_force_estimator.ros.conversions import JointIndex  # noqa: E402


def _run(n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(1, n + 1) * 1e-3
    q = np.round(0.01 * np.sin(2 * np.pi * 0.5 * t) / 2.5e-7) * 2.5e-7
    tw = t[4::5]
    fz = 0.3 * np.sin(2 * np.pi * 0.5 * tw) + 0.05
    return t, q, tw, fz


CONFIGS = offline.Configs(ObserverConfig(offline_velocity='causal'),
                          FrictionConfig(contact_mode='fixed', contact_length=0.02),
                          CuttingConfig(tare_samples=0))


def test_saturated_rule() -> None:
    assert saturated(9.0, 9.0) and saturated(-1e9, 9.0) and not saturated(8.99, 9.0)
    out = drop_saturated([0.1, 9.0, -12.0, 1e9, -0.5], 9.0)
    assert np.isnan(out[[1, 2, 3]]).all() and list(out[[0, 4]]) == [0.1, -0.5]
    with pytest.raises(ConfigError, match='force_range'):
        CuttingConfig(force_range=0.0)


def test_saturated_wrench_is_dropped_not_used_offline_and_per_sample() -> None:
    """A 1e9 N reading gives no estimate and leaves every other estimate as it was."""
    t, q, tw, fz = _run()
    bad = fz.copy()
    bad[200] = 1e9
    bad[300] = -CONFIGS.cutting.force_range  # at the range: saturated too
    clean = offline.estimate(CONFIGS, t, q, tw, fz)
    est = offline.estimate(CONFIGS, t, q, tw, bad)
    valid = est.cutting.valid
    assert not valid[200] and not valid[300]
    others = np.ones(tw.size, bool)
    others[[200, 300]] = False
    # the cutting core's state does not see the dropped samples: samples before are equal,
    # and none after is NaN or runs away
    assert np.array_equal(est.cutting.cutting_force[:200], clean.cutting.cutting_force[:200])
    assert np.isfinite(est.cutting.cutting_force[others]).all()
    assert np.abs(est.cutting.cutting_force[others]).max() < 2.0
    # the per-sample pipeline (the nodes' core) drops them too: same outputs where valid
    pipe = EstimatorPipeline(*CONFIGS)
    outs: dict[int, float] = {}
    k = 0
    for i, stamp in enumerate(t):
        pipe.on_joint(stamp, q[i])
        while k < tw.size and tw[k] <= stamp:
            force = drop_saturated([bad[k]], CONFIGS.cutting.force_range)[0]
            for result in pipe.on_wrench(tw[k], force, k, None):
                if result.output is not None:
                    outs[result.token] = result.output.cutting_force
            k += 1
    assert 200 not in outs and 300 not in outs
    common = sorted(outs)
    assert np.allclose([outs[j] for j in common], est.cutting.cutting_force[common],
                       atol=1e-12, rtol=0.0)


@pytest.mark.parametrize(('stamps', 'rule'), [
    ([0.001, 0.002, 0.002, 0.003], 'a repeated stamp is refused (None), the state kept'),
    ([0.001, 0.002, 0.0015, 0.0025], 'a stamp that goes back restarts the observers'),
    ([0.001, 0.002, 5.0, 5.001], 'a jump beyond reset_gap restarts the observers'),
])
def test_observer_stamp_rules(stamps: list[float], rule: str) -> None:
    observer = VelocityObserver(ObserverConfig())
    outs = [observer.update(s, 1e-3 * i) for i, s in enumerate(stamps)]
    assert outs[0] is not None and outs[0].reset
    if 'repeated' in rule:
        assert outs[2] is None and outs[3] is not None and not outs[3].reset
    else:
        assert outs[2] is not None and outs[2].reset, rule
        assert outs[3] is not None and not outs[3].reset


def test_joint_state_arrays_of_different_lengths() -> None:
    """More names than positions: the joint's position is missing -> refused (None)."""
    index = JointIndex('needle_insertion')
    names = ['rcm_yaw', 'rcm_pitch', 'needle_insertion']
    assert index.position(names, [0.0, 0.0, 0.5]) == 0.5
    assert index.position(names, [0.0, 0.0]) is None
    assert index.problem(names, [0.0, 0.0]) == ('joint_states name and position arrays differ '
                                                 'in length (3 names, 2 positions)')
    assert index.problem(names, [0.0, 0.0, 0.5, 0.7]).startswith('joint_states name and')
    assert index.position(names, [0.0, 0.0, 0.5, 0.7]) is None
    assert index.problem(['a'], [1.0]) == "joint 'needle_insertion' missing from joint_states"
