"""Print the simulator's speed as a multiple of real time (target >= 50x with 200 elements)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'needle_robot_sim'))

from needle_robot_sim.simulator import SimConfig, Simulator, load_preset  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--preset', default='porcine_tissue')
    parser.add_argument('--elements', type=int, default=200)
    parser.add_argument('--seconds', type=float, default=20.0, help='simulated seconds')
    args = parser.parse_args()
    params = load_preset(args.preset)
    params['elements'] = args.elements
    cfg = SimConfig.from_parameters(params)
    warm = Simulator(cfg)
    warm.run(10)
    warm.step()  # compile / load the numba cache
    n = int(args.seconds / cfg.dt)
    for mode in ('step', 'run'):
        sim = Simulator(cfg)
        t0 = time.perf_counter()
        if mode == 'step':
            for _ in range(min(n, sim.n_steps)):
                sim.step()
                if sim.wrench_due:
                    _ = sim.truth.interaction_force
        else:
            sim.run(min(n, sim.n_steps))
        wall = time.perf_counter() - t0
        sim_t = sim.time
        print(f'{args.preset}, {args.elements} elements, sim.{mode}(): {sim_t:.1f} s simulated '
              f'in {wall:.2f} s wall = {sim_t / wall:.1f}x real time '
              f'({1e6 * wall / sim.step_count:.1f} us/step)')


if __name__ == '__main__':
    main()
