"""How much of the friction the torque channel identifies on its own (a spinning needle).

With the needle spinning, ``torque.z`` measures the shaft's tangential friction times the radius,
with no tip load in it, so it constrains the friction parameters without a tip-free window
(issue 38). This fits the six LuGre parameters (sigma0, sigma1, sigma2, mu_s, mu_c, alpha) of
the spin-aware Model III-B to ``torque.z`` alone, on a spin bag, from a start 0.6-1.6x off the
values the tissue was simulated with (``bags/physical_porcine_tissue.yaml``'s), by output-error
least squares in log parameters (mu_s as mu_c plus a drop): the friction model driven by the
zero-lag velocity, the rotation encoder and the contact of the estimate, its predicted torque
against the measured one wherever the shaft is in contact. Printed: each parameter fitted
against the simulated value, and the torque residual (the fit's and the simulated values').

    python benchmarks/spin_torque_fit.py [BAG ...]     # default: the two spin bags
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from needle_force_estimator.bag import BagReader, read_joint_states, read_wrench
from needle_force_estimator.core import friction
from needle_force_estimator.offline import whole_bag as offline

ROOT = Path(__file__).resolve().parents[1]
RADIUS = 0.635e-3  # 18 G: the spin bags' needle
NAMES = ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha')
#: The start, as multiples of the simulated values.
START = (1.6, 0.6, 1.5, 1.3, 0.75, 0.6)


def fit(name: str) -> None:
    """Fit one bag and print the table."""
    with BagReader(ROOT / 'bags' / name) as reader:
        t, q = read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
        _, rotation = read_joint_states(reader, '/needle/joint_states', 'needle_rotation')
        t_wrench, force, torque = read_wrench(reader, '/needle/wrench')
    configs = offline.load_configs(ROOT / 'bags' / 'physical_porcine_tissue.yaml')
    base = dataclasses.replace(configs.friction.still_tissue(), needle_radius=RADIUS)
    configs = configs._replace(friction=base)
    est = offline.estimate(configs, t, q, t_wrench, force[:, 2], rotation=rotation)
    ok = est.joint_valid
    stamps, vel = t[ok], est.velocity
    lengths = est.friction.contact_length
    truth = np.array([getattr(base, n) for n in NAMES])
    used = np.interp(t_wrench, stamps, lengths) > 0.0

    def predicted(x: np.ndarray) -> np.ndarray:
        values = dict(zip(NAMES, x, strict=True))
        values['mu_s'] = values['mu_c'] + x[3]  # the drop
        run = friction.run(stamps, vel.velocity_fast, lengths,
                           dataclasses.replace(base, **values), position=vel.position,
                           rotation=rotation[ok])
        return np.interp(t_wrench, stamps, run.friction_torque)

    def residuals(log_x: np.ndarray) -> np.ndarray:
        return (predicted(np.exp(log_x)) - torque[:, 2])[used] / RADIUS

    start = truth * np.array(START)
    start[3] -= start[4]
    sol = least_squares(residuals, np.log(start), diff_step=1e-3, max_nfev=300)
    x = np.exp(sol.x)
    x[3] += x[4]
    at_truth = truth.copy()
    at_truth[3] -= at_truth[4]
    simulated = residuals(np.log(at_truth))
    print(f'{name}: {sol.nfev} evaluations, torque residual '
          f'{1e6 * RADIUS * np.sqrt(np.mean(sol.fun ** 2)):.1f} uN m RMS (at the simulated '
          f'values {1e6 * RADIUS * np.sqrt(np.mean(simulated ** 2)):.1f})')
    for n, a, b in zip(NAMES, x, truth, strict=True):
        print(f'  {n:<8}{a:>12.4g} (simulated {b:.4g}, ratio {a / b:.3f})')


def main() -> int:
    """Fit each bag named (default: the spin bags)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='*',
                        default=['insert_porcine_spin', 'insert_porcine_spin_oscillating'])
    for name in parser.parse_args().bags:
        fit(name)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
