"""Unit tests of the cutting-force core (pure, synthetic signals)."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

try:  # run from the source tree without colcon (no conftest/pythonpath configured yet)
    import needle_force_estimator  # noqa: F401
except ImportError:  # pragma: no cover - depends on how pytest is started
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from needle_common.params import ConfigError  # noqa: E402
from needle_common.params import ConfigError as ParamsConfigError  # noqa: E402
from needle_force_estimator.core import cutting_kernel  # noqa: E402
from needle_force_estimator.core.cutting import CuttingEstimator  # noqa: E402
from needle_force_estimator.core.cutting_batch import EstimateSeries, run  # noqa: E402
from needle_force_estimator.core.cutting_config import (  # noqa: E402
    CuttingConfig,
    CuttingError,
    CuttingOutput,
    Phase,
)
from needle_force_estimator.core.estimate_buffer import (  # noqa: E402
    EstimateBuffer,
    EstimateStatus,
)

ESTIMATE_PERIOD = 1e-3  # 1 kHz velocity/friction estimates (ros-contract.md)
WRENCH_PERIOD = 5e-3  # 200 Hz wrench
WRENCH_OFFSET = 3e-4  # wrench stamps fall between estimate stamps
NOISE = 3e-3  # [N] sensor noise (a few mN)
RESOLUTION = 2e-3  # [N] sensor quantisation


def _linear_buffer(buffer: EstimateBuffer, stamps: np.ndarray) -> None:
    for t in stamps:
        assert buffer.push(t, 1.0 + 2.0 * t, 3.0 - t, 0.5 * t, 4.0 + t, -2.0 + 7.0 * t, 0.1 * t)


# --- EstimateBuffer ---------------------------------------------------------------------------


def test_interpolation_is_exact_on_linear_signals() -> None:
    buffer = EstimateBuffer(100)
    _linear_buffer(buffer, np.arange(20) * ESTIMATE_PERIOD)
    for t in (0.0, 0.0003, 0.0101, 0.0125, 0.019):
        estimate = buffer.interpolate(t)
        assert estimate.status is EstimateStatus.OK
        expected = (1.0 + 2.0 * t, 3.0 - t, 0.5 * t, 4.0 + t, -2.0 + 7.0 * t, 0.1 * t)
        np.testing.assert_allclose(estimate[:6], expected, rtol=0, atol=1e-12)
        assert -ESTIMATE_PERIOD < estimate.age <= 1e-12  # the later estimate is at/after t


def test_halves_pushed_separately_in_either_order() -> None:
    buffer = EstimateBuffer(10)
    assert buffer.push_velocity(0.0, 0.0, 1.0, 1.0, 0.0)
    assert buffer.newest_stamp is None  # friction half missing: not usable yet
    assert buffer.interpolate(0.0).status is EstimateStatus.MISSING
    assert buffer.push_friction(0.0, 0.5, 0.01)
    assert buffer.push_friction(0.002, 0.7, 0.03)  # friction first this time
    assert buffer.push_velocity(0.002, 0.002, 1.0, 1.0, 0.0)
    assert buffer.push(0.001, 0.001, 1.0, 1.0, 0.0, 0.6, 0.02)  # late one, inserted in order
    assert len(buffer) == 3
    estimate = buffer.interpolate(0.0015)
    assert estimate.status is EstimateStatus.OK
    assert estimate.position == pytest.approx(0.0015, abs=1e-15)
    assert estimate.friction_force == pytest.approx(0.65, abs=1e-12)
    assert estimate.contact_length == pytest.approx(0.025, abs=1e-12)


def test_wait_held_stale_and_missing_statuses() -> None:
    config = CuttingConfig()
    buffer = EstimateBuffer.from_config(config)
    assert buffer.interpolate(1.0, now=1.001).status is EstimateStatus.WAIT
    assert buffer.interpolate(1.0, now=1.0 + config.max_wait).status is EstimateStatus.MISSING
    assert buffer.interpolate(1.0).status is EstimateStatus.MISSING
    _linear_buffer(buffer, 1.0 + np.arange(5) * ESTIMATE_PERIOD)  # newest at 1.004
    t = 1.014
    waiting = buffer.interpolate(t, now=t + 0.5 * config.max_wait)
    assert waiting.status is EstimateStatus.WAIT
    held = buffer.interpolate(t, now=t + config.max_wait)
    assert held.status is EstimateStatus.HELD
    assert held.age == pytest.approx(0.010)
    assert held.position == pytest.approx(1.0 + 2.0 * 1.004)
    assert not held.stale
    stale = buffer.interpolate(1.004 + 2 * config.max_estimate_age)
    assert stale.status is EstimateStatus.STALE
    assert stale.stale
    assert stale.age == pytest.approx(2 * config.max_estimate_age)
    # Wrench older than every estimate: the oldest is held, with a negative age.
    early = buffer.interpolate(0.99)
    assert early.status is EstimateStatus.HELD
    assert early.age == pytest.approx(-0.01)
    assert buffer.interpolate(0.9).status is EstimateStatus.STALE


def test_bracket_across_a_long_gap_is_stale() -> None:
    buffer = EstimateBuffer(10, max_estimate_age=0.05)
    _linear_buffer(buffer, np.array([0.0, 0.3]))
    assert buffer.interpolate(0.15).status is EstimateStatus.STALE
    assert buffer.interpolate(0.29).status is EstimateStatus.OK


def test_ring_evicts_the_oldest_and_refuses_bad_rows() -> None:
    buffer = EstimateBuffer(8)
    _linear_buffer(buffer, np.arange(20) * ESTIMATE_PERIOD)
    assert len(buffer) == 8
    assert buffer.newest_stamp == pytest.approx(0.019)
    oldest = buffer.interpolate(0.0115)  # 0.012 is the oldest row kept
    assert oldest.status is EstimateStatus.HELD
    assert oldest.age == pytest.approx(0.0115 - 0.012)
    assert not buffer.push(0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # older than all, full
    assert not buffer.push(0.03, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert not buffer.push_friction(math.inf, 0.0, 0.0)
    assert len(buffer) == 8


# --- config -----------------------------------------------------------------------------------


def test_config_from_parameters_and_presets() -> None:
    config = CuttingConfig.from_parameters({'mass': 0.013128, 'tare_samples': 10.0, 'x': 1})
    assert config.mass == 0.013128
    assert config.tare_samples == 10 and isinstance(config.tare_samples, int)
    assert CuttingConfig.from_parameters(config.to_parameters()) == config
    assert CuttingConfig().mass == pytest.approx(0.044058)


@pytest.mark.parametrize(
    ('name', 'value', 'allowed'),
    [
        ('mass', -0.01, '> 0.0'),
        ('mass', 0.0, '> 0.0'),
        ('mass', math.nan, 'finite'),
        ('tare_samples', -1, '>= 0'),
        ('tare_samples', 1.5, 'integer'),
        ('tare_samples', True, 'integer'),
        ('max_wait', -0.001, '>= 0.0'),
        ('max_estimate_age', 0.0, '> 0.0'),
        ('stop_velocity', 0.0, '> 0.0'),
        ('puncture_min_force', -0.2, '> 0.0'),
        ('puncture_window', 0.0, '> 0.0'),
        ('puncture_smoothing', 0, '>= 1'),
        ('puncture_speed_ratio', 1.5, '<= 1.0'),
        ('buffer_capacity', 1, '>= 2'),
        ('entry_position', 'a', 'number'),
    ],
)
def test_config_errors_name_parameter_value_and_range(
    name: str, value: object, allowed: str
) -> None:
    with pytest.raises(ConfigError) as error:
        CuttingConfig.from_parameters({name: value})
    message = str(error.value)
    assert message.startswith(f'{name}=')
    assert allowed in message


def test_config_error_is_the_shared_one() -> None:
    assert ConfigError is ParamsConfigError
    assert issubclass(ConfigError, ValueError)


# --- CuttingEstimator -------------------------------------------------------------------------


def test_cutting_force_is_interaction_minus_friction_with_inertia() -> None:
    config = CuttingConfig(mass=0.05, tare_samples=0)
    core = CuttingEstimator(config)
    rng = np.random.default_rng(1)
    for i in range(50):
        force_z, position, velocity, acceleration, friction = rng.normal(size=5)
        out = core.update(i * WRENCH_PERIOD, force_z, position, velocity, acceleration, friction)
        assert out is not None
        assert out.inertial_force == config.mass * acceleration
        assert out.interaction_force == force_z - config.mass * acceleration
        assert out.cutting_force == out.interaction_force - friction
        assert out.friction_force == friction


def test_output_has_every_cutting_force_message_field() -> None:
    fields = [
        'cutting_force', 'interaction_force', 'inertial_force', 'friction_force', 'phase',
        'tip_depth', 'max_depth', 'puncture_detected', 'puncture_count', 'estimate_age',
        'estimate_stale', 'friction_force_std', 'cutting_force_std',
    ]
    assert list(CuttingOutput._fields) == fields
    assert [p.value for p in Phase] == [0, 1, 2, 3, 4, 5]


def _noisy(rng: np.random.Generator, value: float) -> float:
    return round((value + rng.normal(0.0, NOISE)) / RESOLUTION) * RESOLUTION


def test_tare_removes_a_constant_bias() -> None:
    config = CuttingConfig(tare_samples=50)
    core = CuttingEstimator(config)
    rng = np.random.default_rng(2)
    bias = 0.37
    outputs = []
    for i in range(200):
        position = -0.005 if i < 100 else 0.001  # at rest outside, then inside
        tissue = 0.0 if i < 100 else 0.25
        out = core.update(i * WRENCH_PERIOD, _noisy(rng, bias + tissue), position, 0.0, 0.0, 0.0)
        assert out is not None
        outputs.append(out)
    assert core.bias == pytest.approx(bias, abs=2e-3)
    assert core.bias_samples == 50
    assert not core.tare_pending
    inside = np.array([o.interaction_force for o in outputs[100:]])
    assert inside.mean() == pytest.approx(0.25, abs=2e-3)
    # before the first tare completes the mean of its samples so far is off already: no
    # sample carries the offset (the first is its own mean)
    before = np.array([o.interaction_force for o in outputs[:50]])
    assert outputs[0].interaction_force == 0.0
    assert np.abs(before).max() < 0.02


def test_requested_tare_waits_until_outside_and_restarts_on_a_push() -> None:
    config = CuttingConfig(tare_samples=20)
    core = CuttingEstimator(config)
    stamp = iter(np.arange(1000) * WRENCH_PERIOD)
    for _ in range(20):
        core.update(next(stamp), 0.1, -0.01, 0.0, 0.0, 0.0)
    assert core.bias == pytest.approx(0.1)
    assert core.tare(samples=10) == 10
    for _ in range(30):  # inside the tissue: the old bias stays, the tare waits
        core.update(next(stamp), 0.9, 0.01, 0.0, 0.0, 0.0)
    assert core.tare_pending and core.bias == pytest.approx(0.1)
    for _ in range(5):
        core.update(next(stamp), 0.2, -0.01, 0.0, 0.0, 0.0)
    for _ in range(9):  # something pushes on the needle: restarts the collection
        core.update(next(stamp), 0.5, -0.01, 0.0, 0.0, 0.0)
    assert core.tare_pending
    core.update(next(stamp), 0.5, -0.01, 0.0, 0.0, 0.0)
    assert not core.tare_pending
    assert core.bias == pytest.approx(0.5)
    moving = CuttingEstimator(config)  # moving fast outside: no tare samples taken
    for i in range(30):
        moving.update(i * WRENCH_PERIOD, 0.3, -0.01, 0.01, 0.0, 0.0)
    assert moving.tare_pending and moving.bias == 0.0


def test_tare_disabled_and_explicit_sample_count() -> None:
    core = CuttingEstimator(CuttingConfig(tare_samples=0))
    assert not core.tare_pending
    with pytest.raises(CuttingError, match='tare of 0 samples'):
        core.tare()
    core.tare(samples=3)
    for i in range(3):
        core.update(i * WRENCH_PERIOD, 0.2, -0.01, 0.0, 0.0, 0.0)
    assert core.bias == pytest.approx(0.2)


def test_bad_input_is_refused_and_leaves_the_state_untouched() -> None:
    rng = np.random.default_rng(3)
    samples = [
        (i * WRENCH_PERIOD, rng.normal(), -0.01 + 1e-4 * i, 0.005, rng.normal(), rng.normal())
        for i in range(300)
    ]
    clean = CuttingEstimator()
    dirty = CuttingEstimator()
    for i, sample in enumerate(samples):
        if i % 7 == 3:
            t = sample[0]
            assert dirty.update(t, math.nan, *sample[2:]) is None
            assert dirty.update(t, sample[1], math.nan, *sample[3:]) is None
            assert dirty.update(t, *sample[1:5], math.inf) is None
            assert dirty.update(t - 1.0, *sample[1:]) is None  # stamp going backwards
        assert clean.update(*sample) == dirty.update(*sample)
    assert dirty.update(samples[-1][0], *samples[-1][1:]) is None  # repeated stamp


def test_update_estimate_refuses_wait_and_missing() -> None:
    core = CuttingEstimator()
    buffer = EstimateBuffer()
    with pytest.raises(CuttingError, match='WAIT'):
        core.update_estimate(0.0, 0.1, buffer.interpolate(0.0, now=0.0))
    assert core.update_estimate(0.0, 0.1, buffer.interpolate(0.0)) is None


# --- synthetic insertion ----------------------------------------------------------------------

STIFFNESS = 200.0  # [N/m] surface deformation before rupture
PUNCTURE_DEPTH = 0.004  # [m] rupture at 0.8 N
CUT = 0.35  # [N] cutting force while advancing into uncut tissue
FRICTION = 20.0  # [N/m] friction per contact length while moving
HOLD_FRICTION = 10.0  # [N/m] friction per contact length at rest


def _profile(segments: list[tuple[float, float]], start: float) -> Callable[[float], tuple]:
    """Piecewise-constant velocity profile -> (position, velocity) at t."""
    edges = np.cumsum([0.0] + [duration for duration, _ in segments])
    positions = [start]
    for duration, velocity in segments:
        positions.append(positions[-1] + duration * velocity)

    def at(t: float) -> tuple[float, float]:
        k = min(int(np.searchsorted(edges, t, side='right')) - 1, len(segments) - 1)
        velocity = segments[k][1]
        return positions[k] + (t - edges[k]) * velocity, velocity

    return at


def _insertion(
    segments: list[tuple[float, float]],
    *,
    start: float = -0.002,
    bias: float = 0.2,
    seed: int = 4,
    internal_puncture_depth: float | None = None,
) -> dict[str, np.ndarray]:
    """Estimates at 1 kHz and a noisy, biased wrench at 200 Hz for a velocity profile."""
    at = _profile(segments, start)
    duration = sum(d for d, _ in segments)
    t_est = np.arange(0.0, duration, ESTIMATE_PERIOD)
    pos_est, vel_est = np.array([at(t) for t in t_est]).T
    depth = np.maximum(pos_est, 0.0)
    moving = np.abs(vel_est) > 0
    friction = np.where(moving, FRICTION * depth * np.sign(vel_est), HOLD_FRICTION * depth)
    t_w = np.arange(WRENCH_OFFSET, duration - 0.01, WRENCH_PERIOD)
    rng = np.random.default_rng(seed)
    force = np.empty_like(t_w)
    punctured = False
    deepest = 0.0
    internal_done = internal_puncture_depth is None
    for i, t in enumerate(t_w):
        position, velocity = at(t)
        d = max(position, 0.0)
        if position < 0.0:
            tissue = 0.0
        elif not punctured:
            tissue = STIFFNESS * d
            punctured = d >= PUNCTURE_DEPTH
        elif velocity > 0:
            tissue = FRICTION * d + (CUT if d >= deepest else 0.0)
            if not internal_done:
                start_rise = internal_puncture_depth - 0.002
                if start_rise <= d < internal_puncture_depth:
                    tissue += 150.0 * (d - start_rise)  # a layer boundary deforms, then gives
                elif d >= internal_puncture_depth:
                    internal_done = True
        elif velocity < 0:
            tissue = -FRICTION * d
        else:
            tissue = HOLD_FRICTION * d
        deepest = max(deepest, d)
        force[i] = _noisy(rng, bias + tissue)
    return {
        't_est': t_est, 'position': pos_est, 'velocity': vel_est, 'friction': friction,
        't_wrench': t_w, 'force_z': force,
    }


INSERT_HOLD_RETRACT = [
    (0.3, 0.0),  # at rest outside: tare
    (4.0, 0.005),  # insert to 18 mm
    (1.0, 0.0),  # hold
    (2.0, -0.005),  # retract to 8 mm
    (0.5, 0.0),  # hold
    (3.0, 0.005),  # re-insert to 23 mm
]


def _run(data: dict[str, np.ndarray], config: CuttingConfig | None = None, **kwargs):
    config = config if config is not None else CuttingConfig()
    zero = np.zeros_like(data['t_est'])
    return run(
        config, data['t_wrench'], data['force_z'], EstimateSeries(
            data['t_est'], data['position'], data['velocity'], data['velocity'], zero,
            data['friction'], kwargs.pop('contact_length', None)), **kwargs,
    )


def _collapse(phases: np.ndarray) -> list[Phase]:
    sequence: list[Phase] = []
    for phase in phases:
        if not sequence or sequence[-1] != phase:
            sequence.append(Phase(int(phase)))
    return sequence


def test_phase_sequence_on_insert_hold_retract_reinsert() -> None:
    data = _insertion(INSERT_HOLD_RETRACT)
    core = CuttingEstimator()
    series = _run(data, estimator=core)
    assert series.valid.all()
    assert _collapse(series.phase) == [
        Phase.OUTSIDE, Phase.DEFORMING, Phase.CUTTING, Phase.STOPPED, Phase.RETRACTING,
        Phase.STOPPED, Phase.SLIDING, Phase.CUTTING,
    ]
    # The re-insertion cuts again once it passes the old track's end (18 mm).
    cutting_again = np.flatnonzero(series.phase == Phase.CUTTING)[-1]
    assert series.tip_depth[cutting_again] > 0.018
    sliding = series.phase == Phase.SLIDING
    assert series.tip_depth[sliding].max() <= 0.018
    # One puncture, the surface one, near 4 mm; the friction estimator may take the entry here.
    assert series.puncture_detected.sum() == 1
    assert series.puncture_count[-1] == 1
    # the entry is where the force began the rise that ended in the puncture: the surface (0)
    assert core.entry_detected_position == pytest.approx(0.0, abs=5e-4)
    assert core.puncture_positions[0] == pytest.approx(PUNCTURE_DEPTH, abs=3e-4)
    # Bias tared away: F_c is ~CUT while cutting and ~0 while sliding.
    cut = series.cutting_force[series.phase == Phase.CUTTING]
    assert np.median(cut) == pytest.approx(CUT, abs=0.02)
    assert np.abs(np.median(series.cutting_force[sliding])) < 0.02
    assert not series.estimate_stale.any()


@pytest.mark.parametrize('kernel', [True, False])
def test_entry_survives_a_pause_and_a_backward_stroke_before_the_puncture(
        kernel: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    # A velocity-modulated insertion: the tip presses the surface from 0, stops, backs off by
    # 0.5 mm and presses on to the rupture at 4 mm. The entry is still the surface (0), not
    # where the needle advanced again (1.5 mm), in the batch kernel and per sample alike.
    data = _insertion([(0.3, 0.0), (0.8, 0.005), (0.2, 0.0), (0.1, -0.005), (0.2, 0.0),
                       (1.5, 0.005)])
    if not kernel:
        monkeypatch.setattr(cutting_kernel, 'MAX_SMOOTHING', 0)
    core = CuttingEstimator()
    series = _run(data, estimator=core)
    assert series.puncture_detected.sum() == 1
    assert core.puncture_positions[0] == pytest.approx(PUNCTURE_DEPTH, abs=3e-4)
    assert core.entry_detected_position == pytest.approx(0.0, abs=5e-4)


def _springing_back(seed: int = 7) -> dict[str, np.ndarray]:
    """A rupture at which the force steps up, as a fresh surface springs back along the shaft.

    5 mm/s from 2 mm outside; the tip presses the surface (150 N/m) to the rupture at 4 mm
    (0.6 N). There the tip load falls to the cutting force (0.4 N) while the shaft's friction
    jumps to 0.5 N and relaxes to 0.1 N in 25 ms (growing by 40 N/m with depth): the force
    steps +0.3 N, then declines. At 12 mm, 0.3 N above the trough, the friction steps +0.2 N
    once more (a tissue body letting go of the shaft) and stays.
    """
    duration = 3.0
    t_est = np.arange(0.0, duration, ESTIMATE_PERIOD)
    pos_est = -0.002 + 0.005 * t_est
    t_w = np.arange(WRENCH_OFFSET, duration - 0.01, WRENCH_PERIOD)
    position = -0.002 + 0.005 * t_w
    rupture = (PUNCTURE_DEPTH + 0.002) / 0.005  # [s]
    after = np.clip(t_w - rupture, 0.0, None)
    tissue = np.where(position < 0.0, 0.0, 150.0 * np.clip(position, 0.0, None))
    tissue = np.where(t_w >= rupture, 0.4 + 0.1 + 0.4 * np.exp(-after / 0.025)
                      + 40.0 * (position - PUNCTURE_DEPTH)  # the friction grows with depth
                      + np.where(position >= 0.012, 0.2, 0.0), tissue)
    rng = np.random.default_rng(seed)
    force = np.array([_noisy(rng, 0.2 + f) for f in tissue])
    return {'t_est': t_est, 'position': pos_est, 'velocity': np.full_like(t_est, 0.005),
            'friction': np.zeros_like(t_est), 't_wrench': t_w, 'force_z': force}


@pytest.fixture(params=[True, False], ids=['kernel', 'per-sample'])
def springing_back(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
                   ) -> tuple[dict[str, np.ndarray], int]:
    """:func:`_springing_back` and its rupture's wrench index, run by the kernel or per sample."""
    if not request.param:
        monkeypatch.setattr(cutting_kernel, 'MAX_SMOOTHING', 0)
    data = _springing_back()
    return data, int(np.searchsorted(data['t_wrench'], (PUNCTURE_DEPTH + 0.002) / 0.005))


def test_step_rule_detects_a_rupture_that_steps_the_force_up_on_its_own_sample(
        springing_back: tuple[dict[str, np.ndarray], int]) -> None:
    data, rupture = springing_back
    found = {}
    for step in (0.0, 0.1):
        core = CuttingEstimator(CuttingConfig(puncture_step=step))
        series = _run(data, CuttingConfig(puncture_step=step), estimator=core)
        found[step] = np.flatnonzero(series.puncture_detected)
        assert core.entry_detected_position == pytest.approx(0.0, abs=5e-4)
    # 003's drop rule waits for the friction to relax 0.1 N below the smoothed maximum
    assert found[0.0].size == 1
    assert found[0.0][0] - rupture >= 5
    # the step rule: the rupture's own sample; the step inside the tissue (12 mm) is no
    # puncture, and the drop that follows the rupture does not count it twice
    assert found[0.1].tolist() == [rupture]


def test_the_rupture_sample_keeps_the_tip_force_below_the_last_one_without_a_shaft_contact(
        springing_back: tuple[dict[str, np.ndarray], int]) -> None:
    # On the rupture's own sample the friction estimate had no shaft yet (the entry is learnt
    # from this very sample): the +0.3 N step is the shaft's friction, the tip load falls.
    data, rupture = springing_back
    config = CuttingConfig(puncture_step=0.1)
    held = _run(data, config, estimator=CuttingEstimator(config))
    assert held.puncture_detected[rupture]
    assert held.cutting_force[rupture] == held.cutting_force[rupture - 1]
    assert held.interaction_force[rupture] - held.cutting_force[rupture - 1] > 0.2
    assert held.friction_force[rupture] == pytest.approx(
        held.interaction_force[rupture] - held.cutting_force[rupture], abs=1e-12)
    # every other sample is F_int - F_f as given
    others = np.arange(held.cutting_force.size) != rupture
    np.testing.assert_array_equal(held.cutting_force[others],
                                  held.interaction_force[others] - held.friction_force[others])
    # a friction estimate with the shaft in contact is used as it is, and so is a drop's
    contact = np.full_like(data['t_est'], 0.004)
    given = _run(data, config, estimator=CuttingEstimator(config), contact_length=contact)
    assert given.puncture_detected[rupture]
    assert given.cutting_force[rupture] == given.interaction_force[rupture]
    drop = CuttingConfig(puncture_step=0.0)
    series = _run(data, drop, estimator=CuttingEstimator(drop))
    np.testing.assert_array_equal(series.cutting_force, series.interaction_force)


@pytest.mark.parametrize('kernel', [True, False])
def test_step_rule_needs_the_rise_before_the_step(kernel: bool,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    # The tip meets the front of an old track (the needle already inside, friction 0.1 N): the
    # force steps +1.5 N in one sample and stays. No rise came before it, so it is no rupture
    # (the step makes its own 0.3 N rise in the smoothed force), and neither is the sample after
    # it, which departs from the line through the step by -1.5 N (after a rise, by then).
    if not kernel:
        monkeypatch.setattr(cutting_kernel, 'MAX_SMOOTHING', 0)
    t_est = np.arange(0.0, 1.0, ESTIMATE_PERIOD)
    pos_est = 0.02 + 0.005 * t_est
    t_w = np.arange(WRENCH_OFFSET, 0.99, WRENCH_PERIOD)
    rng = np.random.default_rng(8)
    force = np.array([_noisy(rng, 0.2 + 0.1 + (1.5 if t >= 0.5 else 0.0)) for t in t_w])
    data = {'t_est': t_est, 'position': pos_est, 'velocity': np.full_like(t_est, 0.005),
            'friction': np.zeros_like(t_est), 't_wrench': t_w, 'force_z': force}
    config = CuttingConfig(puncture_step=0.1, tare_samples=0)
    series = _run(data, config, estimator=CuttingEstimator(config))
    assert not series.puncture_detected.any()


def test_step_rule_ignores_noise_and_a_smooth_fast_rise() -> None:
    # 100 mm/s into a stiff surface: +31 mN a sample, and the noise; a rise, no step
    config = CuttingConfig(tare_samples=0, puncture_step=0.1)
    for seed in range(5):
        rng = np.random.default_rng(seed)
        core = CuttingEstimator(config)
        for i in range(400):
            position = 5e-4 * i
            out = core.update(i * WRENCH_PERIOD, _noisy(rng, 62.5 * position), position, 0.1,
                              rng.normal(0.0, 0.05), 0.0)
            assert out is not None
            assert not out.puncture_detected
        assert core.puncture_count == 0


def test_max_depth_is_monotone_and_tracks_the_deepest_tip() -> None:
    series = _run(_insertion(INSERT_HOLD_RETRACT))
    assert np.all(np.diff(series.max_depth) >= 0.0)
    np.testing.assert_allclose(
        series.max_depth, np.maximum.accumulate(np.maximum(series.tip_depth, 0.0))
    )
    assert series.max_depth[-1] == pytest.approx(0.023, abs=1e-4)


def test_puncture_once_on_noisy_rise_then_drop() -> None:
    series = _run(_insertion([(0.3, 0.0), (3.0, 0.005)], seed=5))
    assert series.puncture_detected.sum() == 1
    first = int(np.flatnonzero(series.puncture_detected)[0])
    # Detected within a few samples of the rupture (tip at 4 mm).
    assert series.tip_depth[first] == pytest.approx(PUNCTURE_DEPTH, abs=0.2e-3)


def test_internal_puncture_is_counted() -> None:
    data = _insertion([(0.3, 0.0), (4.0, 0.005)], internal_puncture_depth=0.012)
    series = _run(data)
    assert series.puncture_count[-1] == 2
    second = int(np.flatnonzero(series.puncture_detected)[1])
    assert series.tip_depth[second] == pytest.approx(0.012, abs=0.2e-3)


def test_no_puncture_on_noise_alone() -> None:
    config = CuttingConfig(tare_samples=0)
    for seed in range(5):
        rng = np.random.default_rng(seed)
        core = CuttingEstimator(config)
        for i in range(4000):  # 20 s advancing at 5 mm/s with a constant force plus noise
            out = core.update(i * WRENCH_PERIOD, _noisy(rng, 0.5), 0.001 + 2.5e-5 * i, 0.005,
                              rng.normal(0.0, 0.05), 0.0)
            assert out is not None
            assert not out.puncture_detected
        assert core.puncture_count == 0


def test_no_puncture_on_slow_decline_or_stopping() -> None:
    config = CuttingConfig(tare_samples=0)
    core = CuttingEstimator(config)
    rng = np.random.default_rng(6)
    stamp = 0.0
    position = 0.0
    # Rise to 1 N, then a slow 0.5 N decline over 2 s while advancing: not a puncture.
    for force in np.concatenate([np.linspace(0.0, 1.0, 200), np.linspace(1.0, 0.5, 400)]):
        stamp += WRENCH_PERIOD
        position += 0.005 * WRENCH_PERIOD
        assert not core.update(stamp, _noisy(rng, force), position, 0.005, 0.0, 0.0)[7]
    # Rise again, then stop: the force falls while the needle decelerates to rest.
    for force in np.linspace(0.5, 1.5, 200):
        stamp += WRENCH_PERIOD
        position += 0.005 * WRENCH_PERIOD
        assert not core.update(stamp, _noisy(rng, force), position, 0.005, 0.0, 0.0)[7]
    for k in range(40):
        velocity = max(0.005 * (1.0 - k / 4), 0.0)
        stamp += WRENCH_PERIOD
        position += velocity * WRENCH_PERIOD
        force = 1.5 - 0.8 * min(k / 4, 1.0)
        assert not core.update(stamp, _noisy(rng, force), position, velocity, 0.0, 0.0)[7]
    assert core.puncture_count == 0


# --- batch == live ----------------------------------------------------------------------------


def test_batch_equals_live_per_sample_processing() -> None:
    """A node-like loop (separate halves, latencies, held wrench samples) matches run()."""
    data = _insertion(INSERT_HOLD_RETRACT, seed=7)
    # A 200 ms estimate dropout. It ends at 2.203 s, so the first estimate after it is complete
    # (2.2051 s) before the next wrench deadline (2.2053 s): run() assumes zero latency, so live
    # and batch differ only for a sample whose deadline falls within the transport latency.
    keep = ~((data['t_est'] > 2.0) & (data['t_est'] < 2.2025))
    for key in ('t_est', 'position', 'velocity', 'friction'):
        data[key] = data[key][keep]
    config = CuttingConfig()
    acceleration = np.sin(data['t_est'])  # exercise the inertial term too
    contact = np.maximum(data['position'], 0.0)
    batch = run(
        config, data['t_wrench'], data['force_z'], EstimateSeries(
            data['t_est'], data['position'], data['velocity'], 0.5 * data['velocity'],
            acceleration, data['friction'], contact),
    )
    assert (batch.status == EstimateStatus.STALE).any()
    assert (batch.status == EstimateStatus.HELD).any()

    # Events: velocity halves arrive 0.4 ms after their stamp, friction 2.1 ms, wrench 1.2 ms.
    events: list[tuple[float, int, int]] = []
    events += [(t + 4e-4, 0, k) for k, t in enumerate(data['t_est'])]
    events += [(t + 2.1e-3, 1, k) for k, t in enumerate(data['t_est'])]
    events += [(t + 1.2e-3, 2, k) for k, t in enumerate(data['t_wrench'])]
    events.sort()
    buffer = EstimateBuffer.from_config(config)
    core = CuttingEstimator(config)
    pending: list[int] = []
    live: dict[int, CuttingOutput | None] = {}

    def process(now: float) -> None:
        while pending:
            i = pending[0]
            estimate = buffer.interpolate(float(data['t_wrench'][i]), now=now)
            if estimate.status is EstimateStatus.WAIT:
                return
            live[pending.pop(0)] = core.update_estimate(
                float(data['t_wrench'][i]), float(data['force_z'][i]), estimate
            )

    for now, kind, k in events:
        t = float(data['t_est'][k]) if kind < 2 else 0.0
        if kind == 0:
            buffer.push_velocity(t, data['position'][k], data['velocity'][k],
                                 0.5 * data['velocity'][k], acceleration[k])
        elif kind == 1:
            buffer.push_friction(t, data['friction'][k], contact[k])
        else:
            pending.append(k)
        process(now)
    process(math.inf)
    assert len(live) == len(data['t_wrench'])
    for i, out in live.items():
        assert out is not None
        for name, value in zip(CuttingOutput._fields, out, strict=True):
            assert getattr(batch, name)[i] == pytest.approx(value, abs=1e-12, rel=0,
                                                            nan_ok=True), (i, name)


def test_reconfigure_keeps_the_track_and_the_bias() -> None:
    data = _insertion(INSERT_HOLD_RETRACT[:3])
    core = CuttingEstimator()
    _run(data, estimator=core)
    bias, depth, count = core.bias, core.max_depth, core.puncture_count
    core.reconfigure(CuttingConfig(mass=0.013128, puncture_smoothing=3))
    assert core.config.mass == 0.013128
    assert (core.bias, core.max_depth, core.puncture_count) == (bias, depth, count)
    out = core.update(100.0, bias + 0.1, 0.01, 0.005, 1.0, 0.05)
    assert out is not None
    assert out.phase is Phase.SLIDING
    assert out.inertial_force == pytest.approx(0.013128)


@pytest.mark.parametrize(('name', 'mass'), [('needle_a', 0.044058), ('needle_b', 0.013128)])
def test_mass_presets_load(name: str, mass: float) -> None:
    from needle_common.param_files import config_dir, load_parameter_file

    parameters = load_parameter_file(config_dir() / f'{name}.yaml', 'cutting_estimator')
    config = CuttingConfig.from_parameters(parameters)
    assert config.mass == mass  # 002: 44.058 g (18 GA) and 13.128 g (22 GA) with holder
