"""Identification speed: a Model III-B fit on four cycles at 200 Hz (target: <= 10 s).

Simulates the preset ``gellan_a_needle_a`` (002 Table 1 case 1: 0.05 Hz, 25 mm, its four
cycles: 80 s of motion, 16 500 wrench samples at 200 Hz) with the simulator core, builds the
identification recording with the same code ``identify`` runs, and times the pooled Model III-B
fit with the tool's default number of starts (and with one start).

    python benchmarks/bench_identify.py [--starts N]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')  # as the identify tool does (tools/identify.py)

import numpy as np  # noqa: E402

PRESET = Path(__file__).resolve().parents[1] / 'src/needle_robot_sim/config/gellan_a_needle_a.yaml'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--starts', type=int, default=3, help='starts of the timed fit')
    args = parser.parse_args()
    from needle_force_estimator import identify as ident
    from needle_force_estimator.core.friction_config import FrictionConfig
    from needle_force_estimator.core.observer_config import ObserverConfig
    from needle_robot_sim.simulator import Simulator, load_preset

    sim = Simulator({**load_preset(PRESET), 'seed': 1})
    rec = sim.run(record=True)
    assert rec is not None
    due = np.flatnonzero((np.arange(rec.time.size) + 1) % sim.config.wrench_decimation == 0)
    base = FrictionConfig(contact_mode='tracked', entry_position=0.0, tissue_thickness=0.076,
                          velocity_source='slow')
    recording = ident.make_recording(
        'case1_4_cycles', rec.time, rec.joint_positions[:, 2], rec.time[due], rec.wrench[due, 2],
        observer_config=ObserverConfig(fast_gains=(100.0, 2500.0), slow_gains=(400.0, 40000.0)),
        friction_config=base, mass=sim.config.needle.mass)
    cycles = ident.cycle_masks(recording)
    segment = [(recording, np.ones(recording.size, dtype=bool))]
    ident.fit_model(segment, 'III-B', base, n_starts=1, max_nfev=3)  # JIT caches, imports
    for starts in dict.fromkeys((args.starts, 1)):
        started = time.perf_counter()
        fit = ident.fit_model(segment, 'III-B', base, n_starts=starts)
        elapsed = time.perf_counter() - started
        print(f'Model III-B fit, {len(cycles)} cycles, {recording.size} samples at 200 Hz, '
              f'{starts} start(s): {elapsed:.2f} s wall ({fit.evaluations} simulations, '
              f'{1e3 * elapsed / max(fit.evaluations, 1):.1f} ms each), RMSE '
              f'{1e3 * fit.rmse:.1f} mN')


if __name__ == '__main__':
    main()
