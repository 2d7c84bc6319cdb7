"""README command 1: the demo pipeline, scored against the simulator's ground truth.

robot_sim (insert-hold-retract into the porcine preset, sim time) -> velocity_observer ->
friction_estimator (Model III-B) -> cutting_estimator, each a separate ``ros2 run`` process,
every topic recorded to a bag under ``bags/demo/``; then one table: RMSE and max error of
velocity, friction and cutting force against the truth, and the samples processed.

    python tools/demo.py [--real-time-factor R] [--pipeline] [--keep N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from ros_harness import RosProcess, isolate_environment  # noqa: E402


def _share(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package))


def main() -> int:
    """Run the demo; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='simulated seconds per second (0 = as fast as possible; 1, the '
                        'default, is the fastest the four processes keep up with on 2 cores)')
    parser.add_argument('--pipeline', action='store_true',
                        help='run the three estimators as one needle_pipeline process')
    parser.add_argument('--preset', default='porcine_tissue')
    args = parser.parse_args()
    isolate_environment()
    params = _share('needle_force_estimator') / 'config' / f'{args.preset}.yaml'
    if not params.is_file():
        print(f'demo: no estimator parameters for preset {args.preset} ({params})')
        return 1
    bag = ROOT / 'bags' / 'demo' / time.strftime(f'{args.preset}_%Y%m%d_%H%M%S')
    bag.parent.mkdir(parents=True, exist_ok=True)
    sim_time = ['-p', 'use_sim_time:=true']
    procs: list[RosProcess] = []
    try:
        procs.append(RosProcess('needle_force_estimator', 'bag_recorder',
                                ['-o', str(bag), '-e', '^/needle/'], ros_args=sim_time))
        stages = ['needle_pipeline'] if args.pipeline else [
            'velocity_observer', 'friction_estimator', 'cutting_estimator']
        for exe in stages:
            procs.append(RosProcess('needle_force_estimator', exe,
                                    ros_args=[*sim_time, '--params-file', str(params)]))
        time.sleep(2.0)
        for proc in procs:
            if proc.returncode is not None:
                print(proc.output())
                raise RuntimeError(f'{proc.cmd} exited with {proc.returncode}')
        print(f'demo: robot_sim preset {args.preset}, real_time_factor '
              f'{args.real_time_factor:g}, estimators: {", ".join(stages)}', flush=True)
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *sim_time, '-p', f'preset:={args.preset}',
            '-p', f'real_time_factor:={args.real_time_factor}', '-p', 'start_delay:=0.5',
            '-p', 'wait_for_subscribers:=2'])  # the recorder and an estimator
        code = sim.wait(timeout=600)
        print(sim.output().strip().splitlines()[-1])
        if code != 0:
            raise RuntimeError(f'robot_sim exited with {code}:\n{sim.output()}')
        time.sleep(1.0)  # the last estimates reach the recorder
    finally:
        for proc in reversed(procs):
            proc.stop(timeout=60.0)  # the recorder drains its queue before closing the bag
    for proc in procs:
        if os.environ.get('NEEDLE_DEMO_VERBOSE'):
            print(proc.output())
        tail = [line for line in proc.output().splitlines()
                if 'samples' in line or 'published' in line or 'bag_recorder' in line
                or line.startswith('  /')]
        print('\n'.join(tail))
    from needle_force_estimator import evaluation
    scores = evaluation.score(evaluation.read_topics(str(bag)))
    print(f'\nEstimates against the ground truth ({bag.relative_to(ROOT)}):')
    print(evaluation.table(scores))
    rrd = bag.with_suffix('.rrd')
    res = subprocess.run(['ros2', 'run', 'needle_force_estimator', 'rerun_view', '--bag',
                          str(bag), '--save', str(rrd)], capture_output=True, text=True,
                         env=dict(os.environ))
    if res.returncode == 0:
        print(f'\nRerun recording: {rrd.relative_to(ROOT)} (open it with `rerun {rrd}`)')
    else:
        print(f'\nrerun_view failed ({res.returncode}): {res.stderr.strip()[-500:]}')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
