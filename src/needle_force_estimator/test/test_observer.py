"""Tests of the fast/slow high-gain velocity observers (001 eq. 1-3)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from needle_common.param_files import config_dir, load_parameter_file
from needle_common.params import ConfigError
from needle_force_estimator.core.observer import VelocityObserver, psi, run, slow_fast_response
from needle_force_estimator.core.observer_config import ObserverConfig

T = 1e-3


def _ramp(n: int, velocity: float, *, start: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    stamps = 10.0 + np.arange(n) * T
    return stamps, start + velocity * (stamps - stamps[0])


def _sine_fit(t: npt.NDArray[np.float64], y: npt.NDArray[np.float64], f: float) -> complex:
    """Least-squares phasor of y at frequency f (y ~ Re(A exp(j 2 pi f t)))."""
    w = 2.0 * math.pi * f
    design = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    (c, s, _), *_ = np.linalg.lstsq(design, y, rcond=None)
    return complex(c, -s)


# --------------------------------------------------------------------------- configuration


def test_defaults() -> None:
    cfg = ObserverConfig()
    assert cfg.fast_gains == (40.0, 400.0)
    assert cfg.slow_gains == (9.0, 20.25)
    assert cfg.joint == 'needle_insertion'
    assert ObserverConfig.from_parameters(cfg.to_parameters()) == cfg


@pytest.mark.parametrize(
    ('params', 'pattern'),
    [
        ({'slow_gains': [9.0, -1.0]},
         r'^slow_gains=\[9\.0, -1\.0\]: a2 must be > 0 \(s\^2 \+ a1 s \+ a2 must be Hurwitz\)$'),
        ({'fast_gains': [-40.0, 400.0]}, r'^fast_gains=\[-40\.0, 400\.0\]: a1 must be > 0'),
        ({'fast_gains': [40.0]}, r'^fast_gains=\[40\.0\]: must be a list of two numbers'),
        ({'joint_scale': 0.0}, r'^joint_scale=0\.0: must be != 0$'),
        ({'epsilon': 0.0}, r'^epsilon=0\.0: must be > 0\.0$'),
        ({'reset_gap': -1.0}, r'^reset_gap=-1\.0: must be > 0\.0$'),
        ({'acceleration_cutoff': math.nan}, r'^acceleration_cutoff=nan: must be finite$'),
        ({'joint': ''}, r"^joint='': must be a non-empty string$"),
    ],
)
def test_config_errors(params: dict[str, object], pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        ObserverConfig.from_parameters(params)


def test_from_parameters_ignores_other_names() -> None:
    cfg = ObserverConfig.from_parameters({'use_sim_time': True, 'slow_gains': (22, 121)})
    assert cfg.slow_gains == (22.0, 121.0)


@pytest.mark.parametrize(('name', 'a1s'), [('gelatin', 9.0), ('agar', 22.0)])
def test_presets(name: str, a1s: float) -> None:
    params = load_parameter_file(config_dir() / f'paper_observer_{name}.yaml', 'velocity_observer')
    cfg = ObserverConfig.from_parameters(params)
    assert cfg.slow_gains == (a1s, a1s * a1s / 4.0)
    assert set(params) <= set(ObserverConfig.parameter_names())


# --------------------------------------------------------------------------- time handling


def test_first_sample_initialises() -> None:
    observer = VelocityObserver()
    out = observer.update(1.0, 0.03)
    assert out is not None
    assert out.reset
    assert out.position == 0.03
    assert (out.velocity_fast, out.velocity_slow, out.acceleration) == (0.0, 0.0, 0.0)
    second = observer.update(1.001, 0.03)
    assert second is not None and not second.reset


def test_constant_velocity_is_exact_after_settling() -> None:
    stamps, positions = _ramp(10000, 0.005)
    result = run(stamps, positions)
    assert result.reset[0] and not result.reset[1:].any()
    np.testing.assert_allclose(result.velocity_fast[-100:], 0.005, rtol=1e-9)
    np.testing.assert_allclose(result.velocity_slow[-100:], 0.005, rtol=1e-9)
    np.testing.assert_allclose(result.acceleration[-100:], 0.0, atol=1e-9)
    np.testing.assert_array_equal(result.position, positions)


def test_joint_scale() -> None:
    stamps, positions = _ramp(4000, 0.005)
    result = run(stamps, 2.0 * positions, ObserverConfig(joint_scale=2.0))
    np.testing.assert_allclose(result.velocity_fast[-10:], 0.005, rtol=1e-9)
    np.testing.assert_allclose(result.position, positions, rtol=1e-15)


def test_dropped_samples_are_bridged() -> None:
    stamps, positions = _ramp(12000, -0.004)
    keep = np.arange(stamps.size) % 5 != 4
    result = run(stamps[keep], positions[keep])
    assert not result.reset[1:].any()
    np.testing.assert_allclose(result.velocity_fast[-100:], -0.004, rtol=1e-9)
    np.testing.assert_allclose(result.velocity_slow[-100:], -0.004, rtol=1e-9)
    np.testing.assert_allclose(result.acceleration[-100:], 0.0, atol=1e-9)


def test_gap_resets() -> None:
    cfg = ObserverConfig(reset_gap=0.05)
    observer = VelocityObserver(cfg)
    for i in range(2000):
        observer.update(i * T, 0.01 * i * T)
    bridged = observer.update(1.999 + 0.05, 0.01 * (1.999 + 0.05))  # gap == reset_gap: bridged
    assert bridged is not None and not bridged.reset
    out = observer.update(2.049 + 0.0501, 0.5)  # gap > reset_gap
    assert out is not None and out.reset
    assert (out.velocity_fast, out.velocity_slow) == (0.0, 0.0)
    assert out.position == 0.5


def test_backwards_clock_resets() -> None:
    observer = VelocityObserver()
    for i in range(100):
        observer.update(5.0 + i * T, 0.01 * i * T)
    out = observer.update(4.0, 0.2)
    assert out is not None and out.reset and out.velocity_fast == 0.0
    assert observer.last_stamp == 4.0


def test_repeated_stamp_is_rejected() -> None:
    observer = VelocityObserver()
    observer.update(0.0, 0.0)
    observer.update(T, 1e-5)
    assert observer.update(T, 2e-5) is None
    assert observer.last_stamp == T


@pytest.mark.parametrize(
    ('stamp', 'position'), [(math.nan, 0.0), (math.inf, 0.0), (0.5, math.nan), (0.5, -math.inf)]
)
def test_non_finite_input_leaves_state_untouched(stamp: float, position: float) -> None:
    stamps, positions = _ramp(1000, 0.003)
    clean = VelocityObserver()
    poisoned = VelocityObserver()
    for i, (t, x) in enumerate(zip(stamps, positions, strict=True)):
        expected = clean.update(t, x)
        if i == 500:
            assert poisoned.update(stamp, position) is None
        assert poisoned.update(t, x) == expected


def test_batch_equals_per_sample_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    n = 3000
    stamps = np.cumsum(rng.choice([T, 2 * T, 3 * T], size=n, p=[0.8, 0.15, 0.05]))
    positions = 0.02 * np.sin(2 * np.pi * 0.7 * stamps) + 1e-5 * rng.standard_normal(n)
    positions[[100, 900]] = np.nan
    stamps[1500] = stamps[1499]  # repeated stamp
    stamps[2000:] += 0.2  # gap
    stamps[2500:] -= 1.0  # clock jumps back
    batch = run(stamps, positions)
    observer = VelocityObserver()
    for i in range(n):
        out = observer.update(float(stamps[i]), float(positions[i]))
        assert (out is not None) == batch.valid[i]
        if out is None:
            continue
        assert out.reset == batch.reset[i]
        assert out.velocity_fast == batch.velocity_fast[i]
        assert out.velocity_slow == batch.velocity_slow[i]
        assert out.acceleration == batch.acceleration[i]
        assert out.position == batch.position[i]
    assert batch.reset[[0, 2000, 2500]].all()
    assert not batch.valid[[100, 900, 1500]].any()
    assert np.isnan(batch.velocity_fast[100])


def test_process_continues_state() -> None:
    stamps = np.arange(2000) * T
    positions = 0.01 * np.sin(2 * np.pi * 0.5 * stamps)
    whole = run(stamps, positions)
    observer = VelocityObserver()
    first = observer.process(stamps[:777], positions[:777])
    second = observer.process(stamps[777:], positions[777:])
    np.testing.assert_array_equal(
        np.concatenate([first.velocity_slow, second.velocity_slow]), whole.velocity_slow
    )
    assert observer.update(2000 * T, 0.0) is not None


def test_process_shape_error() -> None:
    with pytest.raises(ConfigError, match='1-D arrays of one length'):
        run(np.zeros(3), np.zeros(4))


# --------------------------------------------------------------------------- acceleration


def test_acceleration_on_constant_acceleration() -> None:
    a0 = 0.02
    stamps = np.arange(5000) * T
    result = run(stamps, 0.5 * a0 * stamps**2)
    np.testing.assert_allclose(result.acceleration[-100:], a0, rtol=1e-7)
    # The velocity lag on a ramp is constant, so its slope is exact too.
    np.testing.assert_allclose(np.diff(result.velocity_fast[-100:]) / T, a0, rtol=1e-6)


def test_acceleration_noise_and_finiteness() -> None:
    """Encoder quantisation (1 um) and noise: finite, and the cutoff sets the noise level."""
    stamps = np.arange(20000) * T
    clean_positions = 0.01 * np.sin(2 * np.pi * stamps)
    rng = np.random.default_rng(2)
    noisy_positions = np.round(
        (clean_positions + 2e-6 * rng.standard_normal(stamps.size)) / 1e-6
    ) * 1e-6
    noise_rms = []
    for cutoff in (5.0, 50.0):
        cfg = ObserverConfig(acceleration_cutoff=cutoff)
        clean = run(stamps, clean_positions, cfg).acceleration
        noisy = run(stamps, noisy_positions, cfg).acceleration
        assert np.isfinite(noisy).all()
        noise_rms.append(float(np.sqrt(np.mean((noisy[5000:] - clean[5000:]) ** 2))))
        # Low-pass: amplitude at 1 Hz within the fast observer's and filter's attenuation.
        amplitude = abs(_sine_fit(stamps[5000:], clean[5000:], 1.0))
        assert 0.85 * 0.01 * (2 * np.pi) ** 2 < amplitude < 1.01 * 0.01 * (2 * np.pi) ** 2
    assert noise_rms[0] < 0.05 * 0.01 * (2 * np.pi) ** 2
    assert noise_rms[0] < 0.5 * noise_rms[1]


# --------------------------------------------------------------------------- frequency response


def test_psi_dc_and_high_gain_limit() -> None:
    assert psi(1.0, 40.0, 400.0, T) == 0.0  # velocity of a constant position
    w = 2 * np.pi * 1e-3
    # At low frequency Psi ~ differentiator with lag a1/a2: Psi(e^{jwT}) ~ j w (1 - j w a1/a2).
    ratio = psi(np.exp(1j * w * T), 40.0, 400.0, T) / (1j * w)
    assert abs(ratio - (1.0 - 1j * w * 40.0 / 400.0)) < 1e-5


@pytest.mark.parametrize(('frequency', 'a1s'), [(0.1, 9.0), (0.5, 9.0), (0.1, 22.0), (2.0, 22.0)])
def test_frequency_response_matches_simulation(frequency: float, a1s: float) -> None:
    cfg = ObserverConfig(slow_gains=(a1s, a1s * a1s / 4.0))
    periods = 3
    settle = 5.0
    stamps = np.arange(round((settle + periods / frequency) / T)) * T
    positions = 0.02 * np.sin(2 * np.pi * frequency * stamps)
    result = run(stamps, positions, cfg)
    steady = stamps >= stamps[-1] - periods / frequency + 0.5 * T
    fast = _sine_fit(stamps[steady], result.velocity_fast[steady], frequency)
    slow = _sine_fit(stamps[steady], result.velocity_slow[steady], frequency)
    magnitude, phase = slow_fast_response(frequency, T, cfg.fast_gains, cfg.slow_gains)
    assert abs(slow) / abs(fast) == pytest.approx(magnitude, rel=1e-5)
    assert np.angle(slow / fast) == pytest.approx(phase, abs=1e-5)


def test_paper_frequency_figures() -> None:
    """0.1 Hz slow-vs-fast lag for gelatin (a1s = 9) and agar (a1s = 22) at T = 1 ms.

    001 (discussion of Fig. 6) reports, at f_in = 0.1 Hz: gelatin attenuation 1.67 % and phase
    delay 12.36 deg; agar 0.19 % and 2.99 deg. H(z) from eq. 2-3 gives
    gelatin 1 - |H| = 1.809 %, arg H = -12.300 deg; agar 0.225 %, -2.940 deg. The phases agree to
    0.06 deg, the attenuations to 0.14 / 0.04 percentage points; the continuous-time limit
    (T -> 0) gives the same 1.815 % / 12.298 deg, so the gap is not a sampling effect (the paper's
    figures were presumably read off its Bode plot; T itself is not stated in 001).
    """
    expected = {9.0: (1.809, -12.300, 1.67, 12.36), 22.0: (0.225, -2.940, 0.19, 2.99)}
    for a1s, (attenuation, phase_deg, paper_att, paper_phase) in expected.items():
        magnitude, phase = slow_fast_response(0.1, T, (40.0, 400.0), (a1s, a1s * a1s / 4.0))
        assert 100.0 * (1.0 - magnitude) == pytest.approx(attenuation, abs=5e-4)
        assert math.degrees(phase) == pytest.approx(phase_deg, abs=5e-4)
        assert abs(100.0 * (1.0 - magnitude) - paper_att) < 0.15
        assert abs(-math.degrees(phase) - paper_phase) < 0.1


def test_frequency_response_arrays_and_errors() -> None:
    magnitude, phase = slow_fast_response(np.array([0.01, 0.1, 1.0]), T, (40, 400), (9, 20.25))
    assert magnitude.shape == (3,) and np.all(np.diff(magnitude) < 0) and np.all(phase < 0)
    with pytest.raises(ConfigError, match='slow_gains'):
        slow_fast_response(0.1, T, (40, 400), (9, -1))
    with pytest.raises(ConfigError, match='sample_time'):
        slow_fast_response(0.1, 0.0, (40, 400), (9, 20.25))


@pytest.mark.parametrize('n', [16, 17, 1024, 1025])
def test_segment_step_median_equals_numpy(n: int) -> None:
    from needle_force_estimator.core.observer import _median
    rng = np.random.default_rng(n)
    for _ in range(50):
        values = rng.normal(1e-3, 1e-5, n)
        values[rng.integers(0, n, 3)] = values[0]  # ties
        assert _median(values) == float(np.median(values))
    values[n // 3] = np.nan
    assert math.isnan(_median(values)) and math.isnan(float(np.median(values)))
