"""The friction model of a spinning needle: the vector LuGre bristle (math.md, the last section).

The slip at the shaft surface is ``u = (v, omega r)``; the rotation joint's encoder gives
``omega r`` (the step's tangential displacement over dt through the encoder velocity's low-pass).
Checked against the closed forms (steady sliding: the axial force ``g(|u|) v / |u|`` per load,
the exact step for a held u), and without spin against the 1-D model bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from needle_force_estimator.core import friction_kernels as fk
from needle_force_estimator.core.friction import FrictionModel, run, stribeck
from needle_force_estimator.core.friction_config import MODELS, FrictionConfig

RADIUS = 0.635e-3  # 18 G, 002's needle A
BASE = FrictionConfig()  # 002 Table 4 case 1, Model III-B


def _config(**changes: object) -> FrictionConfig:
    return FrictionConfig.from_parameters({**BASE.to_parameters(), **changes})


DRIVES = {
    'velocity': {'bristle_drive': 'velocity', 'velocity_filter': 0.0},
    'displacement': {'bristle_drive': 'displacement', 'tissue': 'rigid',
                     'velocity_filter': 0.0, 'displacement_deadband': 0.0},
    'suite': {'tissue': 'rigid'},  # the suite's default drive (encoder velocity, learnt count)
    'tissue': {'bristle_drive': 'displacement', 'tissue': 'kelvin_voigt',
               'tissue_stiffness': 400.0, 'tissue_damping': 300.0},
}


def _recording(n: int = 6000, spin: float = 4.0 * math.pi, seed: int = 3
               ) -> tuple[np.ndarray, ...]:
    """An insertion with reversals: stamps, velocity, position, contact length, rotation."""
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.uniform(8e-4, 1.2e-3, n))
    velocity = 0.0127 * np.sin(2 * np.pi * 0.25 * stamps)
    position = np.concatenate(([0.0], np.cumsum(velocity[1:] * np.diff(stamps))))
    position = np.round(position / 2.5e-7) * 2.5e-7  # the insertion encoder's count
    length = np.clip(0.01 + position, 0.0, None)
    rotation = np.round(spin * stamps / 3.927e-5) * 3.927e-5  # the rotation encoder's count
    return stamps, velocity, position, length, rotation


@pytest.mark.parametrize('drive', list(DRIVES))
@pytest.mark.parametrize('model', MODELS)
def test_no_spin_is_the_1d_model_bit_for_bit(drive: str, model: str) -> None:
    stamps, velocity, position, length, rotation = _recording()
    cfg = _config(model=model, contact_mode='tracked', **DRIVES[drive])
    spinning = _config(model=model, contact_mode='tracked', needle_radius=RADIUS,
                       **DRIVES[drive])
    today = run(stamps, velocity, length, cfg, position=position)
    held = np.full(stamps.size, 1.25)  # a rotation joint that does not turn
    missing = np.full(stamps.size, np.nan)  # no rotation joint in the joint states
    for config, turn in ((spinning, held), (spinning, missing), (cfg, rotation)):
        out = run(stamps, velocity, length, config, position=position, rotation=turn)
        for name in ('force', 'bristle_state', 'normal_load', 'relative_velocity', 'force_std'):
            np.testing.assert_array_equal(getattr(out, name), getattr(today, name), err_msg=name)
        assert not np.any(out.friction_torque[out.valid])
        assert not np.any(out.spin_velocity[out.valid])


@pytest.mark.parametrize('drive', ['velocity', 'displacement', 'suite'])
@pytest.mark.parametrize('model', ['II', 'III-B'])
def test_steady_sliding_closed_form(drive: str, model: str) -> None:
    # constant axial and tangential slip: f = g(|u|) u/|u| + sigma2 u per load (Model II; the
    # distributed model's transport beta v z makes it sigma0 u / c + sigma2 u, c = sigma0 |u|/g
    # - beta v); torque = r F_t
    n, dt, v, spin = 20000, 1e-3, 0.0127, 4.0 * math.pi
    stamps = np.arange(n) * dt
    position = v * stamps
    cfg = _config(model=model, contact_mode='fixed', contact_length=0.076,
                  needle_radius=RADIUS, **DRIVES[drive])
    out = run(stamps, np.full(n, v), 0.076, cfg, position=position, rotation=spin * stamps)
    vt = spin * RADIUS
    speed = math.hypot(v, vt)
    g = stribeck(speed, cfg.mu_s, cfg.mu_c, cfg.alpha)
    load = out.normal_load[-1]
    assert load == pytest.approx(1.0, rel=1e-12)
    assert out.spin_velocity[-1] == pytest.approx(vt, rel=1e-9)
    beta = (fk.beta_iii_b(0.076, cfg.shape_exponent, cfg.ramp_width) if model == 'III-B'
            else 0.0)
    c = cfg.sigma0 * speed / g - beta * v
    assert out.force[-1] == pytest.approx(load * (cfg.sigma0 * v / c + cfg.sigma2 * v),
                                          rel=1e-9)
    assert out.friction_torque[-1] == pytest.approx(
        RADIUS * load * (cfg.sigma0 * vt / c + cfg.sigma2 * vt), rel=1e-9)
    if model == 'II':
        assert out.force[-1] == pytest.approx(g * v / speed + cfg.sigma2 * v, rel=1e-9)
    # the spin lowers the axial friction below the 1-D model's steady state
    blind = run(stamps, np.full(n, v), 0.076, _config(model=model, contact_mode='fixed',
                                                      contact_length=0.076, **DRIVES[drive]),
                position=position)
    assert out.force[-1] < blind.force[-1] - 0.1 * g


def test_vector_step_closed_form() -> None:
    # beta = 0: z <- z_ss + (z - z_ss) exp(-sigma0 |u| dt / g), z_ss = g u / (sigma0 |u|)
    sigma0, g, dt = 1203.0, 0.3, 2e-3
    u = np.array([0.0127, -0.008])
    z = np.array([-1e-4, 2e-4])
    z_new, zt_new, z_dot, zt_dot = fk.bristle_step_vector(z[0], z[1], u[0], u[1], dt, 0.0,
                                                          sigma0, g, 1.0)
    speed = float(np.sqrt(u @ u))
    z_ss = g * u / (sigma0 * speed)
    expected = z_ss + (z - z_ss) * math.exp(-sigma0 * speed * dt / g)
    np.testing.assert_allclose([z_new, zt_new], expected, rtol=1e-12)
    np.testing.assert_allclose([z_dot, zt_dot],
                               u - sigma0 * speed / g * np.array([z_new, zt_new]), rtol=1e-12)
    # c < 0 (the transport beta v outgrowing the decay): clamped onto the circle |z| = z_max,
    # pushed outward there so held with no rate
    z_max = 1e-5
    held = fk.bristle_step_vector(0.0, z_max, 0.01, 0.01, 1.0, 1e4, sigma0, g, z_max)
    assert math.hypot(held[0], held[1]) == pytest.approx(z_max, rel=1e-12)
    assert held[2:] == (0.0, 0.0)


@pytest.mark.parametrize('drive', list(DRIVES))
@pytest.mark.parametrize('model', MODELS)
def test_per_sample_equals_batch_with_spin(drive: str, model: str) -> None:
    stamps, velocity, position, length, rotation = _recording(n=3000)
    rotation[100:150] = np.nan  # the rotation joint missing from some messages
    velocity[[10, 20]] = np.nan
    cfg = _config(model=model, contact_mode='tracked', needle_radius=RADIUS, **DRIVES[drive])
    batch = run(stamps, velocity, length, cfg, position=position, rotation=rotation)
    friction = FrictionModel(cfg)
    for i in range(stamps.size):
        out = friction.update(float(stamps[i]), float(velocity[i]), float(length[i]),
                              float(position[i]), float(rotation[i]))
        assert (out is not None) == batch.valid[i]
        if out is not None:
            assert out.force == batch.force[i]
            assert out.friction_torque == batch.friction_torque[i]
            assert out.spin_velocity == batch.spin_velocity[i]
    spinning = batch.valid & (length > 0.0)
    if model in ('I', 'karnopp'):  # the static models take no spin
        assert not np.any(batch.friction_torque[batch.valid])
    else:
        assert np.any(batch.friction_torque[spinning] != 0.0)


def test_spin_state_carries_over_batches() -> None:
    stamps, velocity, position, length, rotation = _recording(n=3000)
    cfg = _config(contact_mode='tracked', needle_radius=RADIUS, **DRIVES['suite'])
    whole = run(stamps, velocity, length, cfg, position=position, rotation=rotation)
    model = FrictionModel(cfg)
    parts = [model.process(stamps[a:b], velocity[a:b], length[a:b], position[a:b],
                           rotation[a:b]) for a, b in ((0, 1234), (1234, 3000))]
    np.testing.assert_array_equal(np.concatenate([p.friction_torque for p in parts]),
                                  whole.friction_torque)
    np.testing.assert_array_equal(np.concatenate([p.force for p in parts]), whole.force)


# --------------------------------------------------------------------------- the torque channel


def test_torque_evidence_recovers_the_friction_scale() -> None:
    from needle_force_estimator.offline.torque_evidence import TorqueEvidence

    rng = np.random.default_rng(8)
    n = 4000
    stamps = np.arange(n) * 5e-3
    predicted = np.where(stamps < 2.0, 0.0, 4e-4 * (1.0 + 0.5 * np.sin(stamps)))
    bias, noise, scale = -1.5e-5, 2e-5, 0.8
    measured = bias + scale * predicted + noise * rng.standard_normal(n)
    friction = predicted / RADIUS * 1.6  # an axial friction along with it
    tip = np.full(n, 0.3)
    run = TorqueEvidence(20.0, 0.3).run(stamps, measured, predicted, friction, tip)
    assert np.all(run.scale[stamps < 2.0] == 1.0)  # no torque predicted yet: the model's
    np.testing.assert_array_equal(run.friction_force[stamps < 2.0], friction[stamps < 2.0])
    assert run.scale[-1] == pytest.approx(scale, abs=0.01)
    np.testing.assert_allclose(run.friction_force, run.scale * friction, rtol=1e-12)
    np.testing.assert_allclose(run.friction_force + run.cutting_force, friction + tip,
                               rtol=1e-12)


def test_torque_unused_without_memory_or_spin() -> None:
    from needle_force_estimator.offline.torque_evidence import TorqueEvidence

    evidence = TorqueEvidence(5.0, 0.3)
    for k in range(100):  # no torque predicted (not spinning): bias and noise only
        assert evidence.update(k * 5e-3, 1e-5 * (-1) ** k, 0.0) == 1.0
    assert evidence.bias == pytest.approx(0.0, abs=1e-18)
    assert evidence.noise == pytest.approx(1e-5, rel=1e-9)


def test_the_live_nodes_say_they_ignore_the_torque() -> None:
    assert _config(needle_radius=RADIUS, torque_memory=20.0).live_ignores.startswith(
        'torque_memory=20')
    assert _config(needle_radius=RADIUS).live_ignores == ''
    assert _config(torque_memory=20.0).live_ignores == ''  # no spin model: nothing to ignore
