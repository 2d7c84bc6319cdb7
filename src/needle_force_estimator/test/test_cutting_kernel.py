"""The compiled cutting kernel (offline batch path) equals the live per-sample form, bit for bit.

``cutting_batch.run`` with the kernel against the same run with the kernel switched off (the
per-sample :meth:`CuttingEstimator.update_estimate` loop): every output column and the
estimator's state after it (bias, punctures, entry, the detector's queue), in one call and in
pieces, over moving averages of several lengths (numpy's pairwise sum has 8 accumulators).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401
except ImportError:
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import BagReader, read_joint_states, read_wrench  # noqa: E402
from needle_force_estimator.core import cutting_batch, cutting_kernel, observer  # noqa: E402
from needle_force_estimator.core.cutting import CuttingEstimator  # noqa: E402
from needle_force_estimator.core.cutting_config import CuttingConfig  # noqa: E402
from needle_force_estimator.core.estimate_buffer import EstimateColumns  # noqa: E402

BAG = PKG_DIR.parents[1] / 'bags' / 'insert_25mm_s'


def _insertion(rng: np.random.Generator):
    """Estimates and wrench samples of a stepped insertion with punctures, noise, bad samples."""
    t = 1e-3 * np.arange(1, 12_001)
    v = np.where((t % 4.0) < 3.0, 5e-3, -4e-3)
    v[((t > 5.0) & (t < 5.5)) | (t < 0.5)] = 0.0  # a rest outside (the tare), a stop
    position = np.cumsum(v) * 1e-3 - 0.002
    acceleration = np.gradient(v, t)
    friction = 0.3 * np.tanh(v / 1e-3) * np.clip(position, 0, None) / 0.01
    tw = t[::5] + 1e-4
    depth = np.interp(tw, t, position)
    saw = np.clip(depth, 0, None) * 200.0 % 0.3  # rise then sudden drop: punctures
    force = 0.05 + saw + rng.normal(0.0, 0.01, tw.size)
    force[37] = np.nan
    tw[900] = tw[899]  # a repeated stamp: refused
    return tw, force, t, position, v, v * 0.8, acceleration, friction


def _run(args, estimator, pieces=1, *, kernel=True, monkeypatch=None):
    if not kernel:
        monkeypatch.setattr(cutting_kernel, 'MAX_SMOOTHING', 0)
    tw, force = args[0], args[1]
    cuts = []
    for part in np.array_split(np.arange(tw.size), pieces):
        cuts.append(cutting_batch.run(estimator.config, tw[part], force[part],
                                      cutting_batch.EstimateSeries(*args[2:]),
                                      estimator=estimator))
    if not kernel:
        monkeypatch.undo()
    return cutting_batch.CuttingSeries(*(np.concatenate(c) for c in zip(*cuts, strict=True)))


def _state(core: CuttingEstimator) -> str:
    """Every state field, as text (NaN equals NaN)."""
    return repr(({k: v for k, v in vars(core).items() if k not in ('_config', '_smoothing',
                                                                   '_recent')},
                 core._smoothing.tobytes(), list(core._recent)))


@pytest.mark.parametrize('smoothing', [1, 5, 8, 13, 128])
@pytest.mark.parametrize('pieces', [1, 7])
@pytest.mark.parametrize('step', [0.0, 0.1])
def test_kernel_equals_per_sample_updates(smoothing, pieces, step, monkeypatch):
    args = _insertion(np.random.default_rng(smoothing))
    config = CuttingConfig(puncture_smoothing=smoothing, tare_samples=30, puncture_step=step)
    fast_core, slow_core = CuttingEstimator(config), CuttingEstimator(config)
    fast = _run(args, fast_core, pieces)
    slow = _run(args, slow_core, pieces, kernel=False, monkeypatch=monkeypatch)
    for name, a, b in zip(fast._fields, fast, slow, strict=True):
        assert a.dtype == b.dtype, name
        assert a.tobytes() == b.tobytes(), name
    # a 128-sample (0.64 s) moving average smooths the drops away
    assert fast.puncture_detected.sum() >= (5 if smoothing <= 13 else 0)
    assert fast_core.bias_samples == 30
    assert (~fast.valid).sum() == 2  # the NaN force and the repeated stamp
    assert _state(fast_core) == _state(slow_core)


def test_kernel_on_a_reference_bag(monkeypatch):
    with BagReader(BAG) as reader:
        t, q = read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
        tw, force, _ = read_wrench(reader, '/needle/wrench')
    vel = observer.zero_lag(t, q)
    args = (tw, force[:, 2], t, vel.position, vel.velocity_fast, vel.velocity_slow,
            vel.acceleration, np.zeros(t.size))
    fast_core, slow_core = CuttingEstimator(), CuttingEstimator()
    fast = _run(args, fast_core, 3)
    slow = _run(args, slow_core, 3, kernel=False, monkeypatch=monkeypatch)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(fast, slow, strict=True))
    assert fast_core.entry_detected_position is not None
    assert _state(fast_core) == _state(slow_core)


def test_longer_moving_average_takes_the_per_sample_path():
    config = CuttingConfig(puncture_smoothing=cutting_kernel.MAX_SMOOTHING + 1)
    core = CuttingEstimator(config)
    columns = EstimateColumns(np.zeros((1, 6)), np.zeros(1), np.zeros(1, dtype=np.int64))
    assert core.update_many(np.ones(1), np.ones(1), columns) is None


def test_tare_at_contact_is_the_same_on_the_kernel_and_per_sample() -> None:
    """The bias samples when the tip first reaches the surface, both paths."""
    import numpy as np

    from needle_force_estimator.core.cutting import CuttingEstimator
    from needle_force_estimator.core.cutting_batch import EstimateSeries, run
    from needle_force_estimator.core.cutting_config import CuttingConfig

    t = np.arange(400) * 0.005
    position = np.where(t < 0.5, -0.005, -0.005 + 0.01 * (t - 0.5))  # rests 0.5 s, moves in
    velocity = np.where(t < 0.5, 0.0, 0.01)
    series = EstimateSeries(t, position, velocity, velocity, np.zeros_like(t), np.zeros_like(t),
                            np.zeros_like(t))
    for samples, expected in ((50, 50), (500, 100)):  # 100 samples at rest before contact
        config = CuttingConfig(tare_samples=samples)
        kernel = CuttingEstimator(config)
        run(config, t, np.full(t.size, 0.25), series, estimator=kernel)
        per_sample = CuttingEstimator(config)
        for i in range(t.size):
            per_sample.update(t[i], 0.25, position[i], velocity[i], 0.0, 0.0)
        assert kernel.tare_at_contact == per_sample.tare_at_contact
        assert kernel.tare_at_contact is not None
        assert kernel.tare_at_contact <= expected
