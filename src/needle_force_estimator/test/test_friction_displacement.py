"""The estimator's states beyond the papers: displacement-driven bristles, the tissue
state, the encoder play operator and the zero-lag offline velocity.

Checked against closed forms (the bristle equation in displacement form, math.md), against the
paper kernel where both must agree, and against an independent integration (scipy solve_ivp) of
the needle-bristle-tissue ODE.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from needle_common.params import ConfigError
from needle_force_estimator.core import friction, observer
from needle_force_estimator.core.friction import FrictionModel
from needle_force_estimator.core.friction_config import PAPER_OPTIONS, FrictionConfig

MODEL_II = FrictionConfig(model='II', sigma0=1344.0, sigma1=463.0, sigma2=16.0, mu_s=0.735,
                          mu_c=0.034, alpha=92.0, contact_mode='fixed', contact_length=0.076,
                          bristle_drive='displacement', velocity_filter=0.0,
                          displacement_deadband=0.0)  # the raw encoder and the given velocity


def g_of(v: float, cfg: FrictionConfig) -> float:
    return cfg.mu_c + (cfg.mu_s - cfg.mu_c) * math.exp(-cfg.alpha * abs(v))


def test_bristles_follow_the_displacement_closed_form() -> None:
    # constant v from rest: z(x) = z_ss (1 - exp(-sigma0 x / g)), F = sigma0 z + sigma1 dz/dt +
    # sigma2 v with dz/dt = v (1 - sigma0 z / g); then a reversal from there
    cfg = MODEL_II
    v = 2e-3
    t = np.arange(0, 400) * 1e-3
    x = v * t
    x_rev = x[-1] - v * (t[1:] - t[0])
    stamps = np.concatenate([t, t[-1] + t[1:]])
    position = np.concatenate([x, x_rev])
    velocity = np.concatenate([np.full(t.size, v), np.full(t.size - 1, -v)])
    fr = friction.run(stamps, velocity, 0.076, cfg, position=position)
    g = g_of(v, cfg)
    z_ss = g / cfg.sigma0
    z_fwd = z_ss * (1.0 - np.exp(-cfg.sigma0 * x / g))
    z_back = -z_ss + (z_fwd[-1] + z_ss) * np.exp(-cfg.sigma0 * (x[-1] - x_rev) / g)
    z = np.concatenate([z_fwd, z_back])
    np.testing.assert_allclose(fr.bristle_state, z, rtol=1e-9, atol=1e-15)
    z_dot = velocity * (1.0 - cfg.sigma0 * np.sign(velocity) * z / g)
    force = cfg.sigma0 * z + cfg.sigma1 * z_dot + cfg.sigma2 * velocity
    np.testing.assert_allclose(fr.force, force, rtol=1e-9, atol=1e-12)


def test_displacement_drive_equals_velocity_drive_on_held_velocity() -> None:
    # positions that are the exact integral of a piecewise-constant velocity: the bristle state
    # of the two drives is the same exact update (the velocity drive holds v over the step that
    # ends at the sample, i.e. the sample's v times its dt)
    rng = np.random.default_rng(3)
    n = 3000
    stamps = np.arange(n) * 1e-3
    v = np.repeat(rng.uniform(-5e-3, 5e-3, n // 100), 100)
    position = np.concatenate([[0.0], np.cumsum(v[1:] * np.diff(stamps))])
    cfg = dataclasses.replace(MODEL_II, model='III-B', contact_length=0.05)
    by_velocity = friction.run(stamps, v, 0.05, dataclasses.replace(cfg, bristle_drive='velocity'))
    by_displacement = friction.run(stamps, v, 0.05, cfg, position=position)
    np.testing.assert_allclose(by_displacement.bristle_state, by_velocity.bristle_state,
                               rtol=1e-7, atol=1e-12)


def test_play_operator_ignores_a_dither_within_one_count() -> None:
    count = 2.5e-7
    cfg = dataclasses.replace(MODEL_II, displacement_deadband=count)
    model = FrictionModel(cfg)
    t = 0.0
    position = 0.0
    for _ in range(300):  # insert 0.3 mm at 1 mm/s: the bristles load
        t += 1e-3
        position += 1e-6
        model.update(t, 1e-3, 0.076, position)
    held = model.bristle_state
    for k in range(2000):  # servo dither of one count about the stop, velocity ~0
        t += 1e-3
        out = model.update(t, 0.0, 0.076, position - count * (k % 2))
        assert out is not None
    assert model.bristle_state == pytest.approx(held, rel=0, abs=1e-12)
    # without the play the dither ratchets the state down
    raw = FrictionModel(MODEL_II)
    t = 0.0
    position = 0.0
    for _ in range(300):
        t += 1e-3
        position += 1e-6
        raw.update(t, 1e-3, 0.076, position)
    for k in range(2000):
        t += 1e-3
        raw.update(t, 0.0, 0.076, position - count * (k % 2))
    assert raw.bristle_state < 0.8 * held


def test_tissue_state_matches_an_independent_integration() -> None:
    # needle at constant speed into a Kelvin-Voigt tissue: states z (bristle), x_t (tissue);
    # u = dx_t/dt solves c_t u + k_t x_t = F(z, v - u) at every instant
    # liver-like (002: little Stribeck drop): the residual is monotonic in u on [-v, 2v]
    cfg = dataclasses.replace(MODEL_II, sigma0=2000.0, sigma1=100.0, sigma2=20.0, mu_s=0.55,
                              mu_c=0.5, alpha=50.0, tissue='kelvin_voigt', tissue_stiffness=300.0,
                              tissue_damping=60.0)
    v = 3e-3

    def force(z: float, vr: float) -> float:
        g = g_of(vr, cfg)
        z_dot = vr - cfg.sigma0 * abs(vr) / g * z
        return cfg.sigma0 * z + cfg.sigma1 * z_dot + cfg.sigma2 * vr

    def tissue_velocity(z: float, x_t: float) -> float:
        return brentq(lambda u: cfg.tissue_damping * u + cfg.tissue_stiffness * x_t
                      - force(z, v - u), -v, 2.0 * v, xtol=1e-16)

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        z, x_t = y
        u = tissue_velocity(z, x_t)
        vr = v - u
        return [vr - cfg.sigma0 * abs(vr) / g_of(vr, cfg) * z, u]

    stamps = np.arange(0, 3001) * 1e-3
    sol = solve_ivp(rhs, (0.0, stamps[-1]), [0.0, 0.0], t_eval=stamps, method='LSODA',
                    rtol=1e-10, atol=1e-13)
    assert sol.success
    reference = np.array([force(z, v - tissue_velocity(z, x)) for z, x in sol.y.T])
    fr = friction.run(stamps, np.full(stamps.size, v), 0.076, cfg, position=v * stamps)
    # the kernel holds the tissue velocity over each 1 ms step (first order in dt)
    assert np.max(np.abs(fr.force[10:] - reference[10:])) < 5e-3
    assert abs(fr.force[-1] - reference[-1]) < 1e-3
    # the tissue moves: the relative velocity is below the needle's, and above 0
    assert 0.0 < fr.relative_velocity[-1] < v


def test_tissue_relaxes_the_friction_during_a_hold() -> None:
    # after a stop the tissue spring pulls back until k_t x_t = F: the friction decays to the
    # static equilibrium, and stays finite and of the motion's sign
    cfg = dataclasses.replace(MODEL_II, tissue='kelvin_voigt', tissue_stiffness=300.0,
                              tissue_damping=60.0, sigma2=60.0)
    n = 4000
    stamps = np.arange(n) * 1e-3
    v = np.where(stamps < 1.0, 5e-3, 0.0)
    position = np.concatenate([[0.0], np.cumsum(v[1:] * 1e-3)])
    model = FrictionModel(cfg)
    fr = model.process(stamps, v, 0.076, position)
    assert np.all(np.isfinite(fr.force))
    moving = fr.force[999]
    assert 0.0 < fr.force[-1] < moving
    assert model.tissue_displacement * cfg.tissue_stiffness == pytest.approx(fr.force[-1],
                                                                            rel=1e-3)


def test_batch_equals_per_sample_displacement() -> None:
    rng = np.random.default_rng(7)
    n = 2000
    stamps = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))
    position = np.round(0.01 * np.sin(2 * np.pi * 0.5 * stamps) / 2.5e-7) * 2.5e-7
    v = np.gradient(position, stamps)
    v[100] = np.nan
    length = np.clip(position + 0.012, 0.0, None)
    cfg = dataclasses.replace(MODEL_II, model='III-B', tissue='kelvin_voigt',
                              tissue_stiffness=300.0, tissue_damping=100.0,
                              displacement_deadband=2.5e-7)
    whole = friction.run(stamps, v, length, cfg, position=position)
    model = FrictionModel(cfg)
    outs = [model.update(t, vi, li, pi) for t, vi, li, pi in zip(stamps, v, length, position,
                                                                  strict=True)]
    assert outs[100] is None and not whole.valid[100]
    force = np.array([o.force if o is not None else np.nan for o in outs])
    np.testing.assert_array_equal(force, whole.force)
    rel = np.array([o.relative_velocity if o is not None else np.nan for o in outs])
    np.testing.assert_array_equal(rel[whole.valid], whole.relative_velocity[whole.valid])


def test_displacement_needs_the_position() -> None:
    with pytest.raises(ConfigError, match='position'):
        FrictionModel(MODEL_II).process([0.0, 1e-3], [1e-3, 1e-3], 0.076)


@pytest.mark.parametrize('changes, text', [
    ({'tissue': 'kelvin_voigt', 'tissue_stiffness': 10.0, 'tissue_damping': 10.0,
      'bristle_drive': 'velocity'}, 'bristle_drive'),
    ({'tissue': 'kelvin_voigt', 'tissue_stiffness': 10.0}, 'tissue_damping=0.0: must be > 0'),
    ({'tissue_damping': -1.5}, 'tissue_damping'),
    ({'tissue': 'kelvin'}, "tissue='kelvin': must be one of 'unknown', 'rigid', 'kelvin_voigt'"),
    ({'displacement_deadband': -1.5}, 'displacement_deadband'),
    ({'bristle_drive': 'encoder'}, 'bristle_drive'),
])
def test_new_parameters_are_validated(changes: dict[str, object], text: str) -> None:
    with pytest.raises(ConfigError, match=text):
        dataclasses.replace(MODEL_II, **changes)


def test_new_parameters_round_trip() -> None:
    params = dataclasses.replace(MODEL_II, tissue='kelvin_voigt', tissue_stiffness=1.0,
                                 tissue_damping=2.0, displacement_deadband=3e-7).to_parameters()
    assert [params[k] for k in ('tissue', 'tissue_stiffness', 'tissue_damping',
                                'displacement_deadband')] == ['kelvin_voigt', 1.0, 2.0, 3e-7]
    assert FrictionConfig.from_parameters(params).bristle_drive == 'displacement'


def test_zero_lag_velocity_has_no_lag() -> None:
    # a sinusoid at 0.5 Hz on a quantized encoder: the zero-lag velocity is in phase with the
    # true derivative; the causal observer's lags
    stamps = np.arange(0, 20000) * 1e-3
    omega = 2 * np.pi * 0.5
    position = np.round(0.01 * np.sin(omega * stamps) / 2.5e-7) * 2.5e-7
    truth = 0.01 * omega * np.cos(omega * stamps)
    cfg = observer.ObserverConfig()
    causal = observer.run(stamps, position, cfg)
    lagless = observer.zero_lag(stamps, position, cfg)
    inner = slice(2000, -2000)
    amplitude = 0.01 * omega
    assert np.max(np.abs(lagless.velocity_fast[inner] - truth[inner])) < 0.01 * amplitude
    assert np.max(np.abs(causal.velocity_fast[inner] - truth[inner])) > 0.05 * amplitude
    accel = -0.01 * omega ** 2 * np.sin(omega * stamps)
    assert np.max(np.abs(lagless.acceleration[inner] - accel[inner])) < 0.02 * 0.01 * omega ** 2
    np.testing.assert_array_equal(lagless.velocity_slow, causal.velocity_slow)
    np.testing.assert_array_equal(lagless.valid, causal.valid)


def test_zero_lag_filters_each_segment_between_resets() -> None:
    stamps = np.concatenate([np.arange(0, 1000) * 1e-3, 2.0 + np.arange(0, 1000) * 1e-3])
    position = np.concatenate([1e-3 * stamps[:1000], 0.5 - 2e-3 * (stamps[1000:] - 2.0)])
    lagless = observer.zero_lag(stamps, position)
    assert lagless.reset[1000]
    np.testing.assert_allclose(lagless.velocity_fast[100:900], 1e-3, rtol=1e-6)
    np.testing.assert_allclose(lagless.velocity_fast[1100:1900], -2e-3, rtol=1e-6)


def test_offline_velocity_is_validated() -> None:
    with pytest.raises(ConfigError, match='offline_velocity'):
        observer.ObserverConfig(offline_velocity='smooth')
    with pytest.raises(ConfigError, match='zero_lag_cutoff'):
        observer.ObserverConfig(zero_lag_cutoff=0.0)


def test_damping_rate_by_step_closed_form() -> None:
    # damping_rate='step': sigma1 times the state's change over each step (no velocity in it)
    cfg = dataclasses.replace(MODEL_II, damping_rate='step')
    v = 2e-3
    stamps = np.arange(0, 400) * 1e-3
    x = v * stamps
    fr = friction.run(stamps, np.full(stamps.size, v), 0.076, cfg, position=x)
    g = g_of(v, cfg)
    z = g / cfg.sigma0 * (1.0 - np.exp(-cfg.sigma0 * x / g))
    z_dot = np.concatenate([[v - cfg.sigma0 * v / g * z[0]], np.diff(z) / 1e-3])
    np.testing.assert_allclose(fr.force, cfg.sigma0 * z + cfg.sigma1 * z_dot + cfg.sigma2 * v,
                               rtol=1e-7, atol=1e-12)
    with pytest.raises(ConfigError, match='damping_rate'):
        dataclasses.replace(MODEL_II, damping_rate='lagged')


def test_offline_detected_mode_replays_the_zero_lag_velocity() -> None:
    from needle_force_estimator.core.cutting_config import CuttingConfig
    from needle_force_estimator.offline import whole_bag as offline

    stamps = np.arange(1, 3001) * 1e-3
    position = np.round((0.004 * stamps - 0.002) / 2.5e-7) * 2.5e-7
    wrench = stamps[::5]
    configs = offline.Configs(observer.ObserverConfig(),
                              dataclasses.replace(MODEL_II, contact_mode='detected'),
                              CuttingConfig())
    est = offline.estimate(configs, stamps, position, wrench, np.zeros(wrench.size),
                           zero_lag=True)
    expected = observer.zero_lag(stamps, position, configs.observer)
    np.testing.assert_array_equal(est.velocity.velocity_fast, expected.velocity_fast)
    causal = offline.estimate(configs, stamps, position, wrench, np.zeros(wrench.size),
                              zero_lag=False)
    np.testing.assert_array_equal(causal.velocity.velocity_fast,
                                  observer.run(stamps, position).velocity_fast)
    assert offline.velocity_method(configs).startswith('zero_lag')


@pytest.mark.parametrize('cutoff', [10.0, 80.0])
def test_zero_lag_filter_equals_scipy_filtfilt(cutoff: float) -> None:
    # the suite's forward-backward Butterworth (no scipy.signal import at start-up) against
    # scipy's filtfilt with the same padding and steady-state initial conditions
    from scipy.signal import butter, filtfilt

    x = np.cumsum(np.random.default_rng(1).normal(size=5000))
    pad = int(3.0 / (cutoff * 1e-3)) + 1
    b, a = butter(2, cutoff, fs=1000.0)
    np.testing.assert_allclose(observer._filtfilt(x, cutoff, 1e-3, pad, True, True),
                               filtfilt(b, a, x, padlen=pad), rtol=0, atol=1e-9)


def test_tissue_engagement_scales_with_the_contact() -> None:
    # half the thickness in contact drags half the tissue: as a whole tissue of half k_t, c_t
    stamps = np.arange(0, 2000) * 1e-3
    v = np.full(stamps.size, 3e-3)
    contact = dataclasses.replace(MODEL_II, tissue='kelvin_voigt', tissue_stiffness=300.0,
                                  tissue_damping=100.0, tissue_thickness=0.076)
    half = dataclasses.replace(contact, tissue_stiffness=150.0, tissue_damping=50.0,
                               tissue_engagement='whole')
    a = friction.run(stamps, v, 0.038, contact, position=v * stamps)
    b = friction.run(stamps, v, 0.038, half, position=v * stamps)
    np.testing.assert_allclose(a.force, b.force, rtol=1e-12, atol=1e-15)
    full = friction.run(stamps, v, 0.038, dataclasses.replace(contact, tissue_engagement='whole'),
                        position=v * stamps)
    assert not np.allclose(full.force, a.force)


def test_tissue_surface_moves_with_the_tissue_state() -> None:
    # tip inside the tissue (L < thickness): the dragged tissue carries its surface, so the
    # load is F_n(L - x_t) with x_t the tissue displacement before the step; through a slab
    # (L = thickness) both faces move and the load is F_n(L)
    cfg = dataclasses.replace(MODEL_II, model='III-B', tissue='kelvin_voigt',
                              tissue_stiffness=300.0, tissue_damping=60.0, tissue_thickness=0.076)
    intensity = cfg.intensity
    model = FrictionModel(cfg)
    for k in range(1, 1500):
        t = k * 1e-3
        length = 0.03 + 0.01 * t
        x_before = model.tissue_displacement
        out = model.update(t, 0.01, length, position=0.01 * t)
        assert out is not None
        assert out.normal_load == pytest.approx(
            friction.normal_load_iii_b(length - x_before, cfg.ramp_width, intensity), rel=1e-12)
    assert model.tissue_displacement > 1e-3  # dragged forward by ~F/k_t: the shift matters
    out = model.update(1.5, 0.01, 0.076, position=0.015)
    assert out is not None
    assert out.normal_load == pytest.approx(
        friction.normal_load_iii_b(0.076, cfg.ramp_width, intensity), rel=1e-12)


def test_encoder_velocity_is_a_first_order_lowpass_of_the_displacement() -> None:
    # from rest at t = 0 (w starts at the given velocity, 0) the needle moves at constant speed
    # v: the step displacement over dt is v, so w_n = v (1 - exp(-n dt / tau)) exactly
    tau, v, dt = 0.002, 4e-3, 1e-3
    cfg = dataclasses.replace(MODEL_II, velocity_filter=tau)
    stamps = np.arange(0, 200) * dt
    given = np.zeros(stamps.size)  # the observer's velocity: ignored after the first sample
    fr = friction.run(stamps, given, 0.076, cfg, position=v * stamps)
    np.testing.assert_allclose(fr.relative_velocity, v * -np.expm1(-stamps / tau), rtol=1e-12,
                               atol=1e-15)
    # the velocity terms take it: the same force as the model fed that velocity directly
    direct = friction.run(stamps, v * -np.expm1(-stamps / tau), 0.076, MODEL_II,
                          position=v * stamps)
    np.testing.assert_allclose(fr.force, direct.force, rtol=1e-12, atol=1e-15)
    # per sample (the nodes) as in the batch (offline), with the tissue state
    cfg = dataclasses.replace(cfg, tissue='kelvin_voigt', tissue_stiffness=300.0,
                              tissue_damping=100.0)
    batch = friction.run(stamps, given, 0.076, cfg, position=v * stamps)
    model = FrictionModel(cfg)
    for k, t in enumerate(stamps):
        out = model.update(t, 0.0, 0.076, position=v * t)
        assert out is not None
        assert out.force == pytest.approx(batch.force[k], rel=1e-12, abs=1e-15)
        assert out.relative_velocity == pytest.approx(batch.relative_velocity[k], rel=1e-12,
                                                      abs=1e-15)
    # the papers' velocity drive takes the velocity given: the encoder velocity filter is unused
    plain = dataclasses.replace(MODEL_II, bristle_drive='velocity')
    ramp = v * -np.expm1(-stamps / tau)
    np.testing.assert_array_equal(
        friction.run(stamps, ramp, 0.076, dataclasses.replace(plain, velocity_filter=tau)).force,
        friction.run(stamps, ramp, 0.076, plain).force)


def test_the_deadband_is_learnt_as_one_encoder_count() -> None:
    # the default deadband (< 0): the smallest nonzero position step seen so far, per sample as
    # in the batch (in chunks too), with a NaN position skipped; a 1 um encoder at 500 Hz
    count = 1e-6
    rng = np.random.default_rng(5)
    stamps = np.arange(4000) * 2e-3
    position = np.round((0.01 * np.sin(2 * np.pi * 0.25 * stamps)
                         + 3e-6 * rng.standard_normal(stamps.size)) / count) * count
    position[50] = np.nan
    cfg = dataclasses.replace(MODEL_II, model='III-B', displacement_deadband=-1.0,
                              velocity_filter=0.002)
    velocity = np.nan_to_num(np.gradient(position, stamps))
    batch = friction.run(stamps, velocity, 0.05, cfg, position=position)
    model = FrictionModel(cfg)
    outs = [model.update(t, vi, 0.05, pi) for t, vi, pi in zip(stamps, velocity, position,
                                                                strict=True)]
    force = np.array([o.force if o is not None else np.nan for o in outs])
    np.testing.assert_array_equal(force, batch.force)
    assert model.displacement_deadband == pytest.approx(count, rel=1e-6)
    chunked = FrictionModel(cfg)
    parts = [chunked.process(stamps[a:a + 333], velocity[a:a + 333], 0.05, position[a:a + 333])
             for a in range(0, stamps.size, 333)]
    np.testing.assert_array_equal(np.concatenate([p.force for p in parts]), batch.force)
    # the learnt count is the given one's result
    given = friction.run(stamps, velocity, 0.05,
                         dataclasses.replace(cfg, displacement_deadband=count), position=position)
    late = stamps > 1.0  # once a one-count step has been seen
    assert np.nanmax(np.abs(given.force[late] - batch.force[late])) < 1e-3
    # before any step: the raw encoder
    counter = friction.EncoderCount()
    np.testing.assert_allclose(counter.learn_batch(np.array([np.nan, 0.0, 0.0, 2e-6, 3e-6])),
                               [0.0, 0.0, 0.0, 2e-6, 1e-6], rtol=1e-9)


def test_defaults_are_the_suites_estimator_once_the_tissue_is_known() -> None:
    # no tissue state known (the default): the papers' estimator, said at start; a tissue state
    # (tissue: kelvin_voigt) or the rigid tissue (tissue: rigid) gives the suite's
    # displacement-driven estimator
    unknown = FrictionConfig()
    assert (unknown.bristle_drive, unknown.velocity_source) == ('auto', 'auto')  # as declared
    assert (unknown.drive, unknown.source, unknown.fallback) == \
        ('velocity', 'slow', True)
    assert 'tissue: unknown' in unknown.notice and 'tissue: rigid' in unknown.notice
    assert (unknown.tissue, unknown.tissue_known, unknown.has_tissue_state) == \
        ('unknown', False, False)
    for known in (FrictionConfig(tissue='rigid'),
                  FrictionConfig(tissue='kelvin_voigt', tissue_stiffness=300.0,
                                 tissue_damping=100.0)):
        assert known.tissue_known and known.has_tissue_state == (known.tissue == 'kelvin_voigt')
        assert (known.drive, known.source, known.fallback, known.notice) == \
            ('displacement', 'fast', False, '')
        assert known.velocity_filter == 0.002 and known.displacement_deadband < 0.0
    paper = FrictionConfig(**PAPER_OPTIONS)  # type: ignore[arg-type]
    # the declared values survive a round trip (a node's parameters, a FITTED file)
    assert FrictionConfig.from_parameters({**unknown.to_parameters(), 'tissue': 'kelvin_voigt',
                                           'tissue_damping': 50.0}).drive == 'displacement'
    assert (paper.drive, paper.source, paper.fallback) == \
        ('velocity', 'slow', False)
