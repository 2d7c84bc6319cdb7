"""README command 1: the demo pipeline, scored against the simulator's ground truth.

robot_sim (insert-hold-retract into the porcine preset, sim time) -> velocity_observer ->
friction_estimator (Model III-B) -> cutting_estimator, each a separate ``ros2 run`` process
with the suite's estimator (the preset identify fitted from a calibration recording), every
topic recorded to a bag under ``bags/demo/``; then one table: the RMSE of velocity, friction
and tip force against the truth, beside what the papers' estimator (``paper_<preset>.yaml``,
run by ``process_bag`` on the same recorded inputs) gets. The processes' logs go next to the
bag; the last ``--keep`` runs are kept.

    python tools/demo.py [--real-time-factor R] [--pipeline] [--keep N] [--spin RATE]

``--spin RATE`` spins the needle at RATE [rad/s] over the insertion (000's rotational insertion:
robot_sim ``profile.spin:=constant``) and gives the estimator the needle's radius (half the
preset's ``needle.outer_diameter``, as ``needle_radius``): the spin-aware friction.

``--closed-loop`` runs the second demo instead: robot_sim ``profile:=commanded`` ->
needle_pipeline -> insertion_controller, and the Insert goal "stop after the first puncture"
at 1, 5, 12.7 and 25 mm/s, one live run each (the 12.7 mm/s one recorded under
``bags/demo/``); it prints how long and how far the needle went on after the true rupture, to
the detected puncture and to rest (``tools/closed_loop.py``; ``benchmarks/bench_reaction.py``
repeats each speed).

    python tools/demo.py --closed-loop [--preset P] [--keep N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from ros_harness import RosProcess, isolate_environment  # noqa: E402


def _share(package: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package))


def _needle_radius(preset: str) -> float:
    """The robot_sim preset's needle radius [m]: half its ``needle.outer_diameter``."""
    from needle_robot_sim.sim_config import SimConfig, load_preset

    config = SimConfig.from_parameters(
        load_preset(_share('needle_robot_sim') / 'config' / f'{preset}.yaml'))
    return 0.5 * config.needle.outer_diameter


def main() -> int:
    """Run the demo; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='simulated seconds per second (0 = as fast as possible; 1, the '
                        'default, is the fastest the four processes keep up with on 2 cores)')
    parser.add_argument('--pipeline', action='store_true',
                        help='run the three estimators as one needle_pipeline process')
    parser.add_argument('--preset', default='porcine_tissue',
                        help='robot_sim preset and estimator preset (default: %(default)s)')
    parser.add_argument('--keep', type=int, default=3,
                        help='demo runs kept under bags/demo/ (default: %(default)s)')
    parser.add_argument('--closed-loop', action='store_true',
                        help='the second demo: the Insert action stopping at the first '
                        'puncture, at four speeds, and its reaction figures')
    parser.add_argument('--spin', type=float, default=0.0, metavar='RATE',
                        help='spin the needle at RATE [rad/s] (e.g. 12.566: 2 rev/s) and run '
                        'the spin-aware friction (needle_radius from the preset\'s needle)')
    args = parser.parse_args()
    isolate_environment()
    params = _share('needle_force_estimator') / 'config' / f'{args.preset}.yaml'
    if not params.is_file():
        print(f'demo: no estimator parameters for preset {args.preset} ({params})')
        return 1
    if args.closed_loop:
        return _closed_loop(args.preset, params, args.keep)
    bag = ROOT / 'bags' / 'demo' / time.strftime(f'{args.preset}_%Y%m%d_%H%M%S')
    logs = bag.with_suffix('.logs')
    logs.mkdir(parents=True, exist_ok=True)
    sim_time = ['-p', 'use_sim_time:=true']
    procs: list[RosProcess] = []
    try:
        procs.append(RosProcess('needle_force_estimator', 'bag_recorder',
                                ['-o', str(bag), '-e', '^/needle/'], ros_args=sim_time,
                                log_dir=logs))
        stages = ['needle_pipeline'] if args.pipeline else [
            'velocity_observer', 'friction_estimator', 'cutting_estimator']
        radius = _needle_radius(args.preset) if args.spin else 0.0
        for exe in stages:
            spin = []
            if args.spin and exe in ('needle_pipeline', 'friction_estimator'):
                name = 'friction.needle_radius' if exe == 'needle_pipeline' else 'needle_radius'
                spin = ['-p', f'{name}:={radius!r}']
            procs.append(RosProcess('needle_force_estimator', exe,
                                    ros_args=[*sim_time, '--params-file', str(params), *spin],
                                    log_dir=logs))
        time.sleep(2.0)
        for proc in procs:
            if proc.returncode is not None:
                print(proc.output())
                raise RuntimeError(f'{proc.cmd} exited with {proc.returncode}')
        spinning = (f', spinning at {args.spin:g} rad/s (needle_radius {radius:g} m)'
                    if args.spin else '')
        print(f'demo: robot_sim preset {args.preset}, real_time_factor '
              f'{args.real_time_factor:g}, estimators: {", ".join(stages)}{spinning}',
              flush=True)
        spin_args = ['-p', 'profile.spin:=constant', '-p', f'profile.spin_rate:={args.spin!r}'] \
            if args.spin else []
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *sim_time, '-p', f'preset:={args.preset}', *spin_args,
            '-p', f'real_time_factor:={args.real_time_factor}', '-p', 'start_delay:=0.5',
            '-p', 'wait_for_subscribers:=2'], log_dir=logs)  # the recorder and an estimator
        code = sim.wait(timeout=600)
        print(sim.output().strip().splitlines()[-1])
        if code != 0:
            raise RuntimeError(f'robot_sim exited with {code}:\n{sim.output()}')
        time.sleep(1.0)  # the last estimates reach the recorder
    finally:
        for proc in reversed(procs):
            proc.stop(timeout=60.0)  # the recorder drains its queue before closing the bag
    if os.environ.get('NEEDLE_DEMO_VERBOSE'):
        for proc in procs:
            print(proc.output())
    for proc in procs:  # each node's start line and its summary, in start order
        lines = [line for line in proc.output().splitlines()
                 if ('samples' in line or 'published' in line or ' (* = ' in line)
                 and 'WARN' not in line]
        for line in lines:
            print('  ' + line.split(']: ', 1)[-1])
    from needle_force_estimator.offline import evaluation
    topics = evaluation.read_topics(str(bag))
    suite = {s_.label: s_ for s_ in evaluation.score(topics)}
    scale = evaluation.peaks(topics)
    paper = _paper_scores(bag, _share('needle_force_estimator') / 'config'
                          / f'paper_{args.preset}.yaml')
    print(f'\nEstimates against the ground truth ({bag.relative_to(ROOT)}): RMSE, the suite\'s '
          "estimator live beside the papers' (process_bag with paper_"
          f'{args.preset}.yaml on the same recorded inputs); lower is better')
    print(f'  {"":<30}{"truth peak":>12}{"suite (live)":>14}{"papers":>10}'
          f'{"papers / suite":>16}')
    for label, ours in suite.items():
        theirs = paper.get(label)
        cells = f'{scale.get(label, float("nan")):>12.1f}{ours.rmse:>14.3f}'
        if theirs is not None:
            cells += f'{theirs.rmse:>10.3f}{theirs.rmse / ours.rmse if ours.rmse else 0.0:>15.1f}x'
        print(f'  {label:<30}{cells}')
    print('  (truth peak: the largest true value of the row, its scale; friction: the shaft '
          'friction; tip force: what the needle tip feels, the cutting force and the '
          'deformation before a puncture; "sliding" (the truth\'s phase): the needle advances '
          'but the tip cuts nothing, along the track it already cut or while the tissue at the '
          'tip slips with it, so its true force is the tissue pressed ahead of the tip, not '
          'cutting; velocities against the needle\'s and the relative velocity; the floor a '
          'perfect relative velocity would reach: benchmarks/accuracy.py)')
    rrd = bag.with_suffix('.rrd')
    res = subprocess.run(['ros2', 'run', 'needle_force_estimator', 'rerun_view', '--bag',
                          str(bag), '--save', str(rrd)], capture_output=True, text=True,
                         env=dict(os.environ))
    if res.returncode == 0:
        print(f'\nRerun recording: {rrd.relative_to(ROOT)} (open it with `rerun {rrd}`)')
    else:
        print(f'\nrerun_view failed ({res.returncode}): {res.stderr.strip()[-500:]}')
        return 1
    _keep_last(bag.parent, args.keep)
    return 0


def _closed_loop(preset: str, params: Path, keep: int) -> int:
    """The second demo: Insert "stop after the first puncture" at four speeds, live."""
    sys.path.insert(0, str(ROOT / 'tools'))
    import closed_loop

    bag = ROOT / 'bags' / 'demo' / time.strftime(f'closed_loop_{preset}_%Y%m%d_%H%M%S')
    logs = bag.with_suffix('.logs')
    logs.mkdir(parents=True, exist_ok=True)
    reactions = []
    for speed in (0.001, 0.005, 0.0127, 0.025):
        print(f'demo: Insert at {speed * 1e3:g} mm/s, stop after the first puncture '
              f'({preset})', flush=True)
        try:
            reaction = closed_loop.insert_until_puncture(
                speed, preset=preset, params=params, log_dir=logs,
                record=bag if speed == 0.0127 else None)
        except RuntimeError as exc:
            print(f'demo: {exc} (logs: {logs.relative_to(ROOT)})')
            return 1
        print(f'  result {reaction.reason}: {reaction.message}; true rupture at '
              f'{reaction.rupture_depth * 1e3:.2f} mm, at rest {reaction.rest_depth * 1e3:.2f} mm')
        reactions.append(reaction)
    print('\nFrom the true rupture (simulator truth) to the detected puncture (detection), to '
          "the robot's reference slowing (command) and to the needle at rest (stopping):")
    print(closed_loop.table(reactions))
    print(f'\nRecorded (12.7 mm/s): {bag.relative_to(ROOT)} (rerun_view --bag, process_bag)')
    _keep_last(bag.parent, keep)
    return 0


def _paper_scores(bag: Path, params: Path) -> dict[str, Any]:
    """The papers' estimator on the run's recorded inputs (process_bag), scored likewise."""
    from needle_force_estimator.offline import evaluation

    with tempfile.TemporaryDirectory(prefix='demo-paper-') as tmp:
        out = Path(tmp) / 'paper'
        res = subprocess.run(['ros2', 'run', 'needle_force_estimator', 'process_bag', str(bag),
                              str(out), '--params-file', str(params), '--quiet'],
                             capture_output=True, text=True, stdin=subprocess.DEVNULL)
        if res.returncode != 0:
            print(f'demo: process_bag with {params.name} failed: {res.stderr.strip()[-300:]}')
            return {}
        return {s.label: s for s in evaluation.score(evaluation.read_topics(str(out)))}


def _keep_last(folder: Path, keep: int) -> None:
    """Remove all but the newest ``keep`` runs (bag, .rrd, .logs); say what is left."""
    runs = sorted({p.name.split('.')[0] for p in folder.iterdir()})
    for old in runs[:max(len(runs) - keep, 0)]:
        for path in folder.glob(f'{old}*'):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    size = sum(f.stat().st_size for f in folder.rglob('*') if f.is_file())
    kept = min(len(runs), keep)
    print(f'{folder.relative_to(ROOT)}/: the last {kept} run(s), {size / 1e6:.0f} MB '
          f'(python tools/demo.py --keep N)')


if __name__ == '__main__':
    sys.exit(main())
