"""Streamed estimates equal the whole-recording ones: zero-lag to rounding, 'detected' mode.

Compared: :class:`ZeroLagStream` against :func:`observer.zero_lag`, and the streaming
estimator against :func:`offline.whole_bag.estimate` in every estimate field -- zero-lag, and the
'detected' contact mode (whose whole-recording path is the per-sample pipeline) with either
velocity -- on reference bags and on a synthetic run with reversals, stops, jittered stamps,
rejected samples, gaps (observer resets) and a segment too short to filter; a spinning needle's
friction with the rotation joint carried through the pieces. The figures are printed (``-s``).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import BagReader, read_joint_states, read_wrench  # noqa: E402
from needle_force_estimator.core import observer  # noqa: E402
from needle_force_estimator.core.friction_config import FrictionConfig  # noqa: E402
from needle_force_estimator.offline import whole_bag as offline  # noqa: E402
from needle_force_estimator.offline.stream import StreamingEstimator  # noqa: E402
from needle_force_estimator.offline.tissue_stream import ChoosingStream  # noqa: E402
from needle_force_estimator.offline.zero_lag_stream import ZeroLagStream, settle  # noqa: E402

BAGS = PKG_DIR.parents[1] / 'bags'
BAG = BAGS / 'insert_12mm_s'
CONFIG = PKG_DIR / 'config'
#: Largest difference allowed [m/s, m/s^2, N, m]: rounding (the values are ~1e-2 .. 1).
TOLERANCE = 1e-12


def _bag(bag=BAG):
    with BagReader(bag) as reader:
        t_j, q = read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
        t_w, force, _ = read_wrench(reader, '/needle/wrench')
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


def _stream_estimates(configs, t_j, q, t_w, fz, piece, zero_lag=True, kind=StreamingEstimator,
                      rotation=None):
    stream = kind(configs) if kind is ChoosingStream else kind(configs, zero_lag=zero_lag)
    joints, cuts, done = [], [], 0
    for k in range(0, t_j.size, piece):
        joints.append(stream.add_joints(t_j[k:k + piece], q[k:k + piece],
                                        None if rotation is None else rotation[k:k + piece]))
        hi = min(t_w.size, (k + piece) // 5)
        stream.add_wrenches(t_w[done:hi], fz[done:hi])
        done = max(done, hi)
        if (got := stream.cutting_ready()) is not None:
            cuts.append(got.cutting)
    joints.append(stream.finish_joints())
    stream.add_wrenches(t_w[done:], fz[done:])
    if (got := stream.cutting_ready(final=True)) is not None:
        cuts.append(got.cutting)
    joints.append(stream.finish_joints())  # those held for a puncture ('detected')
    joints = [j for j in joints if j is not None]
    assert sum(j.count for j in joints) == t_j.size
    return joints, cuts, stream


def _worst_difference(whole, joints, cuts, *, skip=()):
    """Largest |stream - whole| over every float field; the other fields must be equal."""
    worst = 0.0
    assert np.array_equal(np.concatenate([j.joint_valid for j in joints]), whole.joint_valid)
    assert np.array_equal(np.concatenate([j.friction_valid for j in joints]),
                          whole.friction_valid)
    columns = [(f'{group}.{name}', np.concatenate([getattr(getattr(j, group), name)
                                                  for j in joints]), getattr(expected, name))
               for group, expected in (('velocity', whole.velocity),
                                       ('friction', whole.friction))
               for name in expected._fields]
    columns += [(f'cutting.{name}', np.concatenate([getattr(c, name) for c in cuts]),
                 getattr(whole.cutting, name)) for name in whole.cutting._fields]
    for name, got, want in columns:
        if name in skip:
            continue
        if got.dtype.kind == 'f':
            assert np.array_equal(np.isnan(got), np.isnan(want)), name
            worst = max(worst, float(np.nanmax(np.abs(got - want), initial=0.0)))
        else:  # flags, phases, counts, statuses: equal
            assert np.array_equal(got, want), name
    return worst


@pytest.mark.parametrize('source', ['bag', 'synthetic'])
def test_streaming_estimator_equals_whole_recording_estimate(source):
    t_j, q, t_w, fz = _bag() if source == 'bag' else _synthetic()
    # (one friction model: the tissue bank's search streams through tissue_stream, below)
    configs = offline.Configs(offline.ObserverConfig(),
                              FrictionConfig(contact_mode='tracked', entry_position=0.005,
                                             tissue_search='none'),
                              offline.CuttingConfig())
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=True)
    joints, cuts, _ = _stream_estimates(configs, t_j, q, t_w, fz, 1000)
    worst = _worst_difference(whole, joints, cuts)
    print(f'{source}: max |stream - whole| over every estimate field {worst:.3g}')
    assert worst <= TOLERANCE


@pytest.mark.parametrize(('source', 'zero_lag', 'piece'), [
    ('identification_rigid', True, 1000), ('identification_rigid', False, 333),
    ('identification_case3', True, 4000), ('synthetic', True, 777)])
def test_the_tissue_choice_streams_as_the_whole_recording(source, zero_lag, piece):
    """No tissue state known: the two models and the choice between them, piece by piece."""
    t_j, q, t_w, fz = _synthetic() if source == 'synthetic' else _bag(BAGS / source)
    configs = offline.load_configs(BAGS / 'physical_case1.yaml')
    if source == 'synthetic':  # a shaft inside, the tip behind its deepest point
        configs = configs._replace(friction=dataclasses.replace(
            configs.friction, contact_mode='tracked', entry_position=-0.03))
    assert configs.friction.chooses_tissue
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=zero_lag)
    if zero_lag:  # one model for the whole recording, found by the search: streamed
        chosen, line, _ = offline.search_tissue(configs, t_j, q, t_w, fz, keep=False)
        assert line == whole.tissue_choice
        joints, cuts, _ = _stream_estimates(chosen, t_j, q, t_w, fz, piece, zero_lag)
    else:
        joints, cuts, _ = _stream_estimates(configs, t_j, q, t_w, fz, piece, zero_lag,
                                            kind=ChoosingStream)
    worst = _worst_difference(whole, joints, cuts)
    papers = offline.estimate(configs._replace(friction=dataclasses.replace(
        configs.friction, tissue_search='none')), t_j, q, t_w, fz, zero_lag=zero_lag)
    changed = np.mean(whole.cutting.friction_force != papers.cutting.friction_force)
    print(f'{source}: max |stream - whole| {worst:.3g}; rigid tissue taken on '
          f'{changed:.0%} of the wrench samples')
    assert worst <= TOLERANCE
    if source == 'identification_rigid':  # the slab does not move: the rigid tissue's model
        assert changed > 0.9


@pytest.mark.parametrize(('bag', 'params', 'zero_lag', 'piece'), [
    ('insert_12mm_s', 'paper_porcine_tissue.yaml', False, 1000),
    ('insert_25mm_s', 'paper_porcine_tissue.yaml', True, 37),
    ('identification_case2', 'porcine_tissue.yaml', True, 4000)])
def test_detected_mode_streams_as_the_per_sample_pipeline(bag, params, zero_lag, piece):
    """The entry found by the first puncture takes effect where the live pipeline's does."""
    t_j, q, t_w, fz = _bag(BAGS / bag)
    configs = offline.load_configs(CONFIG / params)
    assert configs.friction.contact_mode == 'detected'
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=zero_lag)
    joints, cuts, stream = _stream_estimates(configs, t_j, q, t_w, fz, piece, zero_lag)
    assert whole.entry_position is not None
    assert stream.core.entry_detected_position == whole.entry_position
    # the per-sample path does not record the friction model's reset flag
    worst = _worst_difference(whole, joints, cuts, skip=('friction.reset',))
    print(f'{bag} detected, zero_lag={zero_lag}: max |stream - whole| {worst:.3g}')
    # (the per-sample path equal bit for bit but the 1-sigma, whose decaying sums the stream
    # forms in closed form: equal to rounding)
    assert worst <= TOLERANCE


def test_puncture_stamp_is_the_step_before_the_detection():
    # the smoothed drop is detected at 0.075 s; the rupture is the largest one-sample step of
    # the interaction force within puncture_window (0.05 s) before it, up (a surface springing
    # back along the shaft) or down (the tip load letting go); a larger step before the window
    # and a refused sample inside it do not count
    from needle_force_estimator.core.cutting_batch import CuttingSeries

    stamps = np.arange(20) * 0.005
    up = np.array([2.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.5, 1.4, 1.3, 1.2, 1.1, 1.0,
                   0.9, 0.8, 0.7, 0.6, 0.5, 0.4])
    down = np.array([2.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.01, 1.02, 1.0, 0.3, 0.25,
                     0.2, 0.15, 0.1, 0.05, 0.0, 0.0, 0.0])
    count = (stamps >= 0.075).astype(np.uint32)
    valid = np.ones(20, dtype=bool)
    valid[9] = False
    n = stamps.size
    nan = np.full(n, np.nan)

    def series(force):
        force = force.copy()
        force[9] = 9.0  # refused (NaN in a real series): not a step
        return CuttingSeries(nan, force, nan, nan, np.zeros(n, np.uint8), nan, nan,
                             count == 1, count, nan, np.zeros(n, bool), np.zeros(n, np.uint8),
                             valid, nan, nan)

    assert offline.puncture_stamp(stamps, series(up), 0.05) == pytest.approx(0.040)
    assert offline.puncture_stamp(stamps, series(down), 0.05) == pytest.approx(0.055)
    assert offline.puncture_stamp(stamps, series(up), 0.0) == pytest.approx(0.075)


def _fresh_insertion_configs(**cutting):
    """velocity_modulated's suite preset: a fresh insertion, the entry from the puncture."""
    import dataclasses

    configs = offline.load_configs(CONFIG / 'gellan_a_needle_a.yaml')
    return offline.Configs(configs.observer,
                           dataclasses.replace(configs.friction, contact_mode='detected'),
                           dataclasses.replace(configs.cutting, **cutting))


def _tip_truth(bag):
    with BagReader(bag) as reader:
        decode = reader.decoder('needle_msgs/msg/InsertionTruth')
        return np.array([(m.cutting_force + m.puncture_force) for m in
                         (decode(r.data) for r in reader.messages(['/needle/sim/truth']))])


def test_zero_lag_contact_starts_at_the_puncture_not_at_its_detection():
    """Offline has the future: the shaft is in contact from the puncture itself.

    velocity_modulated: the surface ruptures at 5.040 s, where the measured force rises (the
    pressed-down surface springs back along the shaft); 003's drop rule (``puncture_step`` 0)
    detects it 35 ms later. The causal run (the live pipeline's) starts the contact after the
    detection and reports the springing-back friction as tip force until then.
    """
    t_j, q, t_w, fz = _bag(BAGS / 'velocity_modulated')
    configs = _fresh_insertion_configs(puncture_step=0.0)
    zero_lag = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=True)
    causal = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=False)
    detected = float(t_w[np.flatnonzero(zero_lag.cutting.puncture_detected)[0]])
    at = offline.puncture_stamp(t_w, zero_lag.cutting, configs.cutting.puncture_window)

    def contact_from(est):
        stamps = t_j[est.joint_valid]
        return float(stamps[np.argmax(est.friction.contact_length > 0.0)])

    assert detected - configs.cutting.puncture_window <= at < detected
    assert contact_from(zero_lag) == pytest.approx(at, abs=1e-9)
    assert contact_from(causal) > detected
    assert zero_lag.entry_position == causal.entry_position
    # against the truth: the tip force between the puncture and its detection
    truth = _tip_truth(BAGS / 'velocity_modulated')
    window = (t_w >= at) & (t_w < detected)
    errors = {name: float(np.max(np.abs(est.cutting.cutting_force[window] - truth[window])))
              for name, est in (('zero_lag', zero_lag), ('causal', causal))}
    print(f'puncture {at:.3f} s, detected {detected:.3f} s; largest tip-force error between '
          f'them [N]: {errors}')
    assert errors['zero_lag'] < 0.5 * errors['causal']


def test_step_rule_starts_the_causal_contact_at_the_rupture():
    """The suite's preset (``puncture_step`` 0.1 N) detects the rupture on its own sample.

    The causal (live) contact then starts with the next estimate, where the zero-lag one
    starts with the drop rule's detection; after the rupture sample the causal tip force is
    as good as the zero-lag one.
    """
    t_j, q, t_w, fz = _bag(BAGS / 'velocity_modulated')
    drop = offline.estimate(_fresh_insertion_configs(puncture_step=0.0), t_j, q, t_w, fz,
                            zero_lag=True)
    rupture = offline.puncture_stamp(t_w, drop.cutting, 0.05)
    configs = _fresh_insertion_configs()
    assert configs.cutting.puncture_step == 0.1
    causal = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=False)
    first = int(np.flatnonzero(causal.cutting.puncture_detected)[0])
    assert t_w[first] == rupture
    assert causal.entry_position == drop.entry_position
    stamps = t_j[causal.joint_valid]
    start = float(stamps[np.argmax(causal.friction.contact_length > 0.0)])
    assert rupture < start <= rupture + 2e-3  # the next joint sample (1 kHz)
    truth = _tip_truth(BAGS / 'velocity_modulated')
    window = (t_w > rupture) & (t_w < rupture + 0.035)  # until the drop rule's detection
    worst = float(np.max(np.abs(causal.cutting.cutting_force[window] - truth[window])))
    print(f'rupture {rupture:.3f} s detected on its sample, contact from {start:.4f} s; '
          f'largest causal tip-force error over the next 35 ms: {worst:.3f} N')
    assert worst < 0.1


@pytest.mark.parametrize('piece', [37, 4000])
def test_puncture_placed_entry_streams_as_the_whole_recording(piece):
    t_j, q, t_w, fz = _bag(BAGS / 'velocity_modulated')
    configs = _fresh_insertion_configs()
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=True)
    joints, cuts, stream = _stream_estimates(configs, t_j, q, t_w, fz, piece, True)
    assert stream.core.entry_detected_position == whole.entry_position
    worst = _worst_difference(whole, joints, cuts)
    print(f'velocity_modulated piece {piece}: max |stream - whole| {worst:.3g}')
    assert worst <= TOLERANCE


SPIN_BAG = BAGS / 'insert_porcine_spin'
#: The 18 G needle's radius [m] (as test_process_bag_spin).
SPIN_RADIUS = 0.635e-3


def _spin_inputs(tmp_path):
    """insert_porcine_spin's joints with the rotation joint of the same messages, wrench;
    the physical values with the needle's radius (no tissue state: the tissue bank)."""
    t_j, q, t_w, fz = _bag(SPIN_BAG)
    with BagReader(SPIN_BAG) as reader:
        t_r, rotation = read_joint_states(reader, '/needle/joint_states', 'needle_rotation')
    assert np.array_equal(t_r, t_j)  # every joint state carries both joints
    radius = tmp_path / 'radius.yaml'
    radius.write_text('/**/friction_estimator:\n  ros__parameters:\n'
                      f'    needle_radius: {SPIN_RADIUS!r}\n')
    configs = offline.load_configs([BAGS / 'physical_porcine_tissue.yaml', radius])
    assert configs.friction.needle_radius == SPIN_RADIUS and configs.friction.chooses_tissue
    return configs, t_j, q, t_w, fz, rotation


@pytest.mark.parametrize(('zero_lag', 'piece'), [(True, 1000), (True, 37), (False, 4096)])
def test_a_spinning_needle_streams_as_the_whole_recording(tmp_path, zero_lag, piece):
    """The rotation joint carried through the pieces (and the pieces held for a puncture) to
    the friction: the estimates equal the whole recording's with the rotation, and differ from
    the spin-blind ones.

    Zero-lag: the tissue bank's search over the whole recording (with the rotation), then the
    model it chose streamed; causal: the bank piece by piece (:class:`ChoosingStream`).
    """
    configs, t_j, q, t_w, fz, rotation = _spin_inputs(tmp_path)
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=zero_lag, rotation=rotation)
    if zero_lag:
        chosen, line, _ = offline.search_tissue(configs, t_j, q, t_w, fz, keep=False,
                                                rotation=rotation)
        assert line == whole.tissue_choice
        joints, cuts, _ = _stream_estimates(chosen, t_j, q, t_w, fz, piece, rotation=rotation)
    else:
        joints, cuts, _ = _stream_estimates(configs, t_j, q, t_w, fz, piece, False,
                                            kind=ChoosingStream, rotation=rotation)
    worst = _worst_difference(whole, joints, cuts,
                              skip=() if zero_lag else ('friction.reset',))
    spin = np.concatenate([j.friction.spin_velocity for j in joints])
    torque = np.concatenate([j.friction.friction_torque for j in joints])
    blind = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=zero_lag)
    changed = float(np.nanmax(np.abs(whole.cutting.friction_force
                                     - blind.cutting.friction_force)))
    print(f'spin, zero_lag={zero_lag}, piece {piece}: max |stream - whole| {worst:.3g}; '
          f'the spin changes the friction by up to {changed:.3g} N')
    assert worst <= TOLERANCE
    # the rotation reached the friction: omega r of the 2 rev/s spin, a torque, another force
    assert np.nanmax(spin) == pytest.approx(4.0 * np.pi * SPIN_RADIUS, rel=0.05)
    assert np.nanmax(torque) > 0.0
    assert changed > 0.01
