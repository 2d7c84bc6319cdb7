"""The zero-lag velocity streamed in pieces equals the whole-recording filter to rounding.

Compared: :class:`ZeroLagStream` against :func:`observer.zero_lag`, and the streaming
estimator (zero-lag) against :func:`offline.estimate` (zero-lag) in every estimate field, on a
reference bag and on a synthetic run with reversals, stops, jittered stamps, rejected samples,
gaps (observer resets) and a segment too short to filter. The figures are printed (``-s``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator import bagio, observer, offline  # noqa: E402
from needle_force_estimator.friction import FrictionConfig  # noqa: E402
from needle_force_estimator.offline_stream import StreamingEstimator  # noqa: E402
from needle_force_estimator.zero_lag_stream import ZeroLagStream, settle  # noqa: E402

BAG = PKG_DIR.parents[1] / 'bags' / 'insert_12mm_s'
#: Largest difference allowed [m/s, m/s^2, N, m]: rounding (the values are ~1e-2 .. 1).
TOLERANCE = 1e-12


def _bag():
    with bagio.BagReader(BAG) as reader:
        t_j, q = bagio.read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
        t_w, force, _ = bagio.read_wrench(reader, '/needle/wrench')
    return t_j, q, t_w, force[:, 2]


def _synthetic():
    """Reversals and stops (a sine with holds), jitter, NaN, repeats, gaps, a short segment."""
    rng = np.random.default_rng(3)
    t = np.arange(30_000) * 1e-3 + rng.normal(0.0, 2e-5, 30_000)
    q = 0.02 * np.sin(2 * np.pi * 0.4 * t) * (np.sin(2 * np.pi * 0.1 * t) > -0.3)
    q += rng.normal(0.0, 2e-6, t.size)
    q[1234] = np.nan
    t[5000] = t[4999]  # a repeated stamp: rejected
    t[12_000:] += 0.2  # a gap: the observers reset
    t[12_010:] += 0.2  # another: a 10-sample segment, too short to filter
    t[20_000:] += 0.07
    wrench_t = t[::5] + 2e-4
    force = 0.5 * np.sin(2 * np.pi * 0.4 * wrench_t) + rng.normal(0.0, 0.01, wrench_t.size)
    return t, q, wrench_t, force


def _stream_velocity(cfg, t, q, piece):
    stream = ZeroLagStream(cfg)
    parts = [stream.process(t[k:k + piece], q[k:k + piece]) for k in range(0, t.size, piece)]
    parts.append(stream.finish())
    return observer.ObserverRun(*(np.concatenate(c) for c in zip(*parts, strict=True)))


@pytest.mark.parametrize('source', ['bag', 'synthetic'])
@pytest.mark.parametrize('piece', [13, 997, 4096, 1_000_000])
def test_stream_equals_whole_recording_velocity(source, piece):
    t, q, _, _ = _bag() if source == 'bag' else _synthetic()
    cfg = observer.ObserverConfig()
    whole = observer.zero_lag(t, q, cfg)
    got = _stream_velocity(cfg, t, q, piece)
    for name in ('position', 'velocity_slow', 'reset', 'valid'):  # the causal columns
        assert np.array_equal(getattr(got, name), getattr(whole, name), equal_nan=True), name
    diff = {name: float(np.nanmax(np.abs(getattr(got, name) - getattr(whole, name))))
            for name in ('velocity_fast', 'acceleration')}
    print(f'{source} piece {piece}: max |stream - whole| {diff}')
    assert max(diff.values()) <= TOLERANCE
    assert np.array_equal(np.isnan(got.velocity_fast), np.isnan(whole.velocity_fast))
    # the filter changed the values (the test compares zero-lag, not causal, values)
    assert not np.allclose(got.velocity_fast[whole.valid],
                           observer.run(t, q, cfg).velocity_fast[whole.valid])


def test_margin_is_where_the_transient_has_died_out():
    # pole radius ^ settle <= 1e-20 (80 Hz and 20 Hz at 1 kHz: ~140 and ~530 samples)
    assert 100 < settle(80.0, 1e-3) < 200 < settle(20.0, 1e-3) < 700
    assert settle(1.0, 1e-3) > 10_000  # a low cutoff rings longer: a wider margin


def _stream_estimates(configs, t_j, q, t_w, fz, piece):
    stream = StreamingEstimator(configs, zero_lag=True)
    joints, cuts, done = [], [], 0
    for k in range(0, t_j.size, piece):
        joints.append(stream.add_joints(t_j[k:k + piece], q[k:k + piece]))
        hi = min(t_w.size, (k + piece) // 5)
        stream.add_wrenches(t_w[done:hi], fz[done:hi])
        done = max(done, hi)
        if (got := stream.cutting_ready()) is not None:
            cuts.append(got.cutting)
    joints.append(stream.finish_joints())
    stream.add_wrenches(t_w[done:], fz[done:])
    if (got := stream.cutting_ready(final=True)) is not None:
        cuts.append(got.cutting)
    joints = [j for j in joints if j is not None]
    assert sum(j.count for j in joints) == t_j.size
    return joints, cuts


@pytest.mark.parametrize('source', ['bag', 'synthetic'])
def test_streaming_estimator_equals_whole_recording_estimate(source):
    t_j, q, t_w, fz = _bag() if source == 'bag' else _synthetic()
    configs = offline.Configs(offline.ObserverConfig(),
                              FrictionConfig(contact_mode='tracked', entry_position=0.005),
                              offline.CuttingConfig())
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=True)
    joints, cuts = _stream_estimates(configs, t_j, q, t_w, fz, 1000)
    worst = 0.0
    assert np.array_equal(np.concatenate([j.joint_valid for j in joints]), whole.joint_valid)
    assert np.array_equal(np.concatenate([j.friction_valid for j in joints]),
                          whole.friction_valid)
    for group, expected in (('velocity', whole.velocity), ('friction', whole.friction)):
        for name in expected._fields:
            got = np.concatenate([getattr(getattr(j, group), name) for j in joints])
            want = getattr(expected, name)
            if got.dtype == bool:
                assert np.array_equal(got, want), name
                continue
            assert np.array_equal(np.isnan(got), np.isnan(want)), name
            worst = max(worst, float(np.nanmax(np.abs(got - want), initial=0.0)))
    for name in whole.cutting._fields:
        got = np.concatenate([getattr(c, name) for c in cuts])
        want = getattr(whole.cutting, name)
        if got.dtype.kind == 'f':
            assert np.array_equal(np.isnan(got), np.isnan(want)), name
            worst = max(worst, float(np.nanmax(np.abs(got - want), initial=0.0)))
        else:  # phases, flags, counts, statuses: equal
            assert np.array_equal(got, want), name
    print(f'{source}: max |stream - whole| over every estimate field {worst:.3g}')
    assert worst <= TOLERANCE
