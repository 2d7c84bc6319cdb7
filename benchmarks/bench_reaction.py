"""Reaction of the closed loop: the Insert goal "stop after the first puncture", live.

For each insertion speed, ``--runs`` live runs (robot_sim ``profile:=commanded`` at real time ->
needle_pipeline with the preset's estimator -> insertion_controller; a new simulator seed per
run), each from 2 mm outside the tissue. Per speed it prints the median and the worst of the
time and needle travel from the true rupture (simulator truth) to the detected puncture
(detection), from there to the robot's reference slowing (command: the estimate's publication,
the controller, the command's hop, the robot's next block), and from there to the needle at rest
(stopping: deceleration at the acceleration limit, the servo settling) -- see
``tools/closed_loop.py``. The joint_commands and truth topics come at 200 Hz, so each delay is
resolved to 5 ms.

    python benchmarks/bench_reaction.py [--speeds 0.001 0.005 0.0127 0.025] [--runs 3]
        [--preset porcine_tissue]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'tests'), str(ROOT / 'tools')]

import closed_loop  # noqa: E402

from ros_harness import isolate_environment  # noqa: E402


def main() -> int:
    """Run the insertions and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--speeds', type=float, nargs='+',
                        default=[0.001, 0.005, 0.0127, 0.025], help='insertion speeds [m/s]')
    parser.add_argument('--runs', type=int, default=3, help='runs per speed')
    parser.add_argument('--preset', default='porcine_tissue', help='robot_sim and estimator '
                        'preset (default: %(default)s)')
    args = parser.parse_args()
    isolate_environment()
    from ament_index_python.packages import get_package_share_directory
    params = Path(get_package_share_directory('needle_force_estimator'), 'config',
                  f'{args.preset}.yaml')
    reactions = []
    from tqdm import tqdm
    runs = [(speed, seed) for speed in args.speeds for seed in range(args.runs)]
    failed: list[str] = []
    for speed, seed in tqdm(runs, desc='insertions', unit='run'):
        try:
            reaction = closed_loop.insert_until_puncture(speed, preset=args.preset,
                                                         params=params, seed=seed)
        except RuntimeError as exc:  # said and counted, the other runs go on
            failed.append(f'{speed * 1e3:g} mm/s seed {seed}: {exc}')
            tqdm.write(failed[-1])
            continue
        tqdm.write(f'{speed * 1e3:6.2f} mm/s seed {seed}: {reaction.reason}, rupture at '
                   f'{reaction.rupture_depth * 1e3:.2f} mm, at rest '
                   f'{reaction.rest_depth * 1e3:.2f} mm, {reaction.total * 1e3:.0f} ms after it '
                   '(the result: '
                   f'{reaction.result_time_to_rest * 1e3:.0f} ms from the decision)')
        reactions.append(reaction)
    print(f'\nInsert "stop after the first puncture" on {args.preset}, live at real time: from '
          'the true rupture')
    print(closed_loop.table(reactions))
    if failed:
        print(f'{len(failed)} of {len(runs)} runs did not reach a puncture stop:')
        print('\n'.join(f'  {line}' for line in failed))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
