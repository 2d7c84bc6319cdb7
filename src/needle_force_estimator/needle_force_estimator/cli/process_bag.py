r"""``process_bag``: run observer -> friction -> cutting over a bag offline, write a result bag.

    ros2 run needle_force_estimator process_bag INPUT_BAG OUTPUT_BAG \\
        [--params-file YAML] [--csv FILE] [--joint-topic T] [--wrench-topic T] [--namespace NS]
    ros2 run needle_force_estimator process_bag BAG_OR_FOLDER [...] OUTPUT_FOLDER \\
        [--workers N | --scheduler ADDRESS] [--csv FOLDER] ...

With several bags, or a folder of bags, every bag is processed in parallel on Dask distributed
(a LocalCluster of ``--workers`` processes, or the cluster at ``--scheduler``) into
``OUTPUT_FOLDER/<bag name>`` (and ``--csv FOLDER/<bag name>.csv``), with a progress bar over
bags; a bag that fails is reported by name and the others go on (exit 2 if any failed).

The output bag holds every input topic (copied byte for byte, with its QoS and definition) plus
``NS/velocity``, ``NS/friction`` and ``NS/cutting_force``, stamped with their input samples'
stamps and logged at their input messages' log times, so it replays and views like a live run.
Input topics that the run re-computes (an earlier estimate on the same topic) are replaced.
``--params-file`` takes the ROS 2 parameter file the live nodes take.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import gc
import heapq
import io
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from needle_common.params import ConfigError

from .. import bag as bagio
from ..compiled import jit
from ..offline import batch
from ..offline import process as process_stream
from ..offline.estimate_cdr import encode
from ..offline.process import ESTIMATE_QOS
from ..offline.whole_bag import (
    Configs,
    Estimates,
    estimate,
    load_configs,
    load_kernels,
    velocity_method,
)
from .help_format import DefaultsHelpFormatter

#: metadata.yaml custom_data key naming the velocity the estimates used (zero-lag or causal).
VELOCITY_KEY = 'needle_force_estimator.velocity'


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='process_bag', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('input_bag', nargs='+', help='rosbag2 directory (MCAP or sqlite3) or '
                        '.mcap file; several, or a folder of bags, for a batch')
    parser.add_argument('output_bag', help='output rosbag2 directory (MCAP); must not exist '
                        '(a batch: the folder of the outputs)')
    parser.add_argument('--params-file', action='append', default=None,
                        help='ROS 2 parameter YAML (velocity_observer, friction_estimator, '
                        'cutting_estimator or needle_pipeline keys); repeat to merge in order')
    parser.add_argument('--csv', help='also write one row per wrench sample to this CSV file '
                        '(columns with units; truth columns when the bag has sim/truth)')
    parser.add_argument('--joint-topic', default='/needle/joint_states',
                        help='sensor_msgs/JointState topic in the bag')
    parser.add_argument('--wrench-topic', default='/needle/wrench',
                        help='geometry_msgs/WrenchStamped topic in the bag')
    parser.add_argument('--namespace', default='/needle', help='namespace of the output topics')
    parser.add_argument('--overwrite', '--force', action='store_true',
                        help='replace an existing output bag and CSV file')
    parser.add_argument('--quiet', action='store_true', help='no progress output')
    parser.add_argument('--workers', type=int, help='batch: LocalCluster worker processes '
                        '(default: one per bag, at most the cores)')
    parser.add_argument('--scheduler', help='batch: address of an existing Dask scheduler')
    parser.add_argument('--causal', action='store_true',
                        help="the live observers' causal velocity, as the nodes compute it "
                        "(default: the params file's offline_velocity, zero_lag unless set)")
    return parser


class _Progress:
    """A one-line progress display on stderr (a bar when stderr is a terminal)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def show(self, stage: str, done: int, total: int) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if done < total and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        fraction = done / total if total else 1.0
        bar = '#' * int(30 * fraction)
        end = '\r' if self.tty and done < total else '\n'
        print(f'{stage:<10} [{bar:<30}] {100 * fraction:5.1f}% ({done}/{total})', end=end,
              file=sys.stderr, flush=True)


def _read(reader: bagio.BagReader, joint_topic: str, wrench_topic: str, joint: str,
          progress: _Progress) -> tuple[list[bagio.BagMessage], dict[str, np.ndarray], str, str]:
    """One pass over the bag: keep every message, parse joint states and wrenches."""
    total = reader.message_count
    progress.show('reading', 0, total)
    messages = reader.read_all()
    progress.show('reading', total, total)
    parse_joint = bagio.joint_state_parser(joint)
    frames = {'joint': '', 'wrench': ''}
    try:
        joints = [m for m in messages if m.topic == joint_topic]
        parsed_joints = [parse_joint(m.data) for m in joints]
        wrenches = [m for m in messages if m.topic == wrench_topic]
        parsed_wrenches = [bagio.parse_wrench(m.data) for m in wrenches]
    except bagio.BagError:
        # The first bad message in log order raises, as the message-by-message pass did.
        for msg in messages:
            if msg.topic == joint_topic:
                parse_joint(msg.data)
            elif msg.topic == wrench_topic:
                bagio.parse_wrench(msg.data)
        raise
    kept = [(m.timestamp_ns, p) for m, p in zip(joints, parsed_joints, strict=True)
            if p is not None]
    if kept:
        first = next(m for m, p in zip(joints, parsed_joints, strict=True) if p is not None)
        frames['joint'] = reader.decode(first).header.frame_id
    if wrenches:
        frames['wrench'] = reader.decode(wrenches[0]).header.frame_id
    arrays = {'joint_stamp_ns': np.array([p[0] for _, p in kept], dtype=np.int64),
              'joint_position': np.array([p[1] for _, p in kept], dtype=np.float64),
              'joint_log_ns': np.array([t for t, _ in kept], dtype=np.int64),
              'wrench_stamp_ns': np.array([p[0] for p in parsed_wrenches], dtype=np.int64),
              'force_z': np.array([p[1][2] for p in parsed_wrenches], dtype=np.float64),
              'wrench_log_ns': np.array([m.timestamp_ns for m in wrenches], dtype=np.int64)}
    return messages, arrays, frames['joint'], frames['wrench']


def _estimate_streams(configs: Configs, est: Estimates, arrays: dict[str, np.ndarray],
                      frames: tuple[str, str], namespace: str
                      ) -> dict[str, tuple[str, np.ndarray, list[bytes]]]:
    """Encode the three estimate topics: topic -> (type, log times, CDR messages)."""
    ok = est.joint_valid
    stamps = arrays['joint_stamp_ns'][ok]
    logs = arrays['joint_log_ns'][ok]
    vel = est.velocity
    velocity = encode('needle_msgs/msg/VelocityEstimate', {
        'position': vel.position, 'velocity_fast': vel.velocity_fast,
        'velocity_slow': vel.velocity_slow, 'acceleration': vel.acceleration,
        'reset': vel.reset}, stamps, {'frame_id': frames[0], 'joint': configs.observer.joint})
    fr_ok = est.friction_valid
    fr = est.friction
    friction = encode('needle_msgs/msg/FrictionEstimate', {
        'force': fr.force[fr_ok], 'bristle_state': fr.bristle_state[fr_ok],
        'contact_length': fr.contact_length[fr_ok], 'normal_load': fr.normal_load[fr_ok],
        'relative_velocity': fr.relative_velocity[fr_ok]}, stamps[fr_ok],
        {'frame_id': frames[0], 'model': configs.friction.model})
    cut = est.cutting
    c_ok = cut.valid
    # the live node reports the detected entry from the first puncture on (NaN before)
    entry = np.full(int(c_ok.sum()), np.nan)
    first = np.flatnonzero(cut.puncture_count[c_ok] > 0)
    if first.size and est.entry_position is not None:
        entry[first[0]:] = est.entry_position
    cutting = encode('needle_msgs/msg/CuttingForce', {
        'cutting_force': cut.cutting_force[c_ok], 'interaction_force': cut.interaction_force[c_ok],
        'inertial_force': cut.inertial_force[c_ok], 'friction_force': cut.friction_force[c_ok],
        'phase': cut.phase[c_ok], 'tip_depth': cut.tip_depth[c_ok],
        'max_depth': cut.max_depth[c_ok], 'puncture_detected': cut.puncture_detected[c_ok],
        'puncture_count': cut.puncture_count[c_ok], 'entry_position': entry,
        'estimate_age': cut.estimate_age[c_ok], 'estimate_stale': cut.estimate_stale[c_ok]},
        arrays['wrench_stamp_ns'][c_ok], {'frame_id': frames[1]})
    ns = namespace.rstrip('/')
    return {f'{ns}/velocity': ('needle_msgs/msg/VelocityEstimate', logs, velocity),
            f'{ns}/friction': ('needle_msgs/msg/FrictionEstimate', logs[fr_ok], friction),
            f'{ns}/cutting_force': ('needle_msgs/msg/CuttingForce',
                                    arrays['wrench_log_ns'][c_ok], cutting)}


def _merged(inputs: list[bagio.BagMessage], replaced: set[str],
            streams: dict[str, tuple[str, np.ndarray, list[bytes]]]
            ) -> Iterator[tuple[int, str, bytes]]:
    """Input and estimate messages in log-time order (inputs first on equal times)."""
    def stream(rank: int, topic: str, logs: np.ndarray, data: list[bytes]
               ) -> Iterator[tuple[int, int, str, bytes]]:
        # A function, not a generator expression in the loop: those bind rank and topic late,
        # and every estimate went to the last topic.
        for t, d in zip(logs.tolist(), data, strict=True):
            yield int(t), rank, topic, d

    sources = [((m.timestamp_ns, 0, m.topic, m.data) for m in inputs if m.topic not in replaced)]
    for rank, (topic, (_, logs, data)) in enumerate(streams.items(), start=1):
        sources.append(stream(rank, topic, logs, data))
    for t, _, topic, data in heapq.merge(*sources, key=lambda row: (row[0], row[1])):
        yield t, topic, data


def _merged_columns(inputs: list[bagio.BagMessage], replaced: set[str],
                    streams: dict[str, tuple[str, np.ndarray, list[bytes]]]
                    ) -> tuple[list[str], np.ndarray, np.ndarray, list[bytes]]:
    """`_merged` as columns: (topic names, topic index, log times, data) in write order.

    A stable sort by (log time, source rank) is the heap merge when every source is in
    log-time order (as the reader and the estimate streams give them); otherwise the merge
    itself runs.
    """
    kept = [m for m in inputs if m.topic not in replaced]
    names = list(dict.fromkeys(m.topic for m in kept))
    position = {name: k for k, name in enumerate(names)}
    index_parts = [np.fromiter((position[m.topic] for m in kept), dtype=np.int64,
                               count=len(kept))]
    time_parts = [np.fromiter((m.timestamp_ns for m in kept), dtype=np.int64, count=len(kept))]
    rank_parts = [np.zeros(len(kept), dtype=np.int64)]
    datas = [m.data for m in kept]
    for rank, (topic, (_, logs, data)) in enumerate(streams.items(), start=1):
        if len(data) != len(logs):
            raise ValueError(f'{topic}: {len(logs)} log times for {len(data)} messages')
        names.append(topic)
        index_parts.append(np.full(len(data), len(names) - 1, dtype=np.int64))
        time_parts.append(np.asarray(logs, dtype=np.int64))
        rank_parts.append(np.full(len(data), rank, dtype=np.int64))
        datas.extend(data)
    if any(np.any(np.diff(t) < 0) for t in time_parts):
        rows = list(_merged(inputs, replaced, streams))
        names = list(dict.fromkeys(topic for _, topic, _ in rows))
        position = {name: k for k, name in enumerate(names)}
        return (names, np.fromiter((position[r[1]] for r in rows), dtype=np.int64,
                                   count=len(rows)),
                np.fromiter((r[0] for r in rows), dtype=np.int64, count=len(rows)),
                [r[2] for r in rows])
    times = np.concatenate(time_parts)
    order = np.lexsort((np.concatenate(rank_parts), times))
    ordered = [datas[i] for i in order.tolist()]
    return names, np.concatenate(index_parts)[order], times[order], ordered


#: CuttingForce PHASE_* values -> names (the CSV's phase column).
PHASE_NAMES = ('outside', 'deforming', 'cutting', 'sliding', 'retracting', 'stopped')
#: InsertionTruth fields copied into the CSV (with their units) when the bag has truth.
TRUTH_COLUMNS = (('cutting_force', 'N'), ('friction_force', 'N'), ('interaction_force', 'N'),
                 ('tip_depth', 'm'), ('needle_velocity', 'm/s'),
                 ('relative_velocity', 'm/s'), ('contact_length', 'm'))


def check_csv_path(path: str | None, overwrite: bool) -> None:
    """Refuse a CSV path before anything is written: missing folder, existing file.

    Raises:
        OSError: Naming the path and the fix.

    """
    if not path:
        return
    target = Path(path)
    folder = target.parent if str(target.parent) else Path('.')
    if not folder.is_dir():
        raise OSError(f'--csv {path}: folder {folder} does not exist')
    if target.exists() and not overwrite:
        raise OSError(f'--csv {path}: file exists (use --overwrite to replace it)')


def csv_truth(reader: bagio.BagReader, inputs: list[bagio.BagMessage], topic: str
              ) -> dict[int, object] | None:
    """Truth messages by stamp [ns] when the bag has ``topic``, else None."""
    if topic not in reader.topics:
        return None
    out: dict[int, object] = {}
    for msg in inputs:
        if msg.topic == topic:
            truth = reader.decode(msg)
            if truth is not None:
                out[truth.header.stamp.sec * 1_000_000_000 + truth.header.stamp.nanosec] = truth
    return out


def write_csv(path: str, est: Estimates, arrays: dict[str, np.ndarray],
              truth: dict[int, object] | None) -> None:
    """One row per processed wrench sample; column names carry their units."""
    cut = est.cutting
    names = ['stamp [s]', 'force_z [N]', 'cutting_force [N]', 'interaction_force [N]',
             'inertial_force [N]', 'friction_force [N]', 'velocity_fast [m/s]',
             'velocity_slow [m/s]', 'phase', 'tip_depth [m]', 'max_depth [m]',
             'entry_position [m]', 'puncture_detected', 'puncture_count', 'estimate_age [s]',
             'estimate_stale']
    if truth is not None:
        names += [f'truth_{name} [{unit}]' for name, unit in TRUTH_COLUMNS] + ['truth_phase']
    wrench_ns = arrays['wrench_stamp_ns']
    stamps = wrench_ns * 1e-9
    ok = est.joint_valid
    joint_t = arrays['joint_stamp_ns'][ok] * 1e-9
    vel = est.velocity
    speeds = [np.interp(stamps, joint_t, np.asarray(column)[ok]) if joint_t.size
              else np.full(stamps.size, np.nan)
              for column in (vel.velocity_fast, vel.velocity_slow)]
    entry = np.full(stamps.size, np.nan)
    first = np.flatnonzero(cut.valid & (cut.puncture_count > 0))
    if first.size and est.entry_position is not None:
        entry[first[0]:] = est.entry_position
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for j in np.flatnonzero(cut.valid):
            phase = int(cut.phase[j])
            row = [f'{stamps[j]:.9f}', repr(float(arrays['force_z'][j])),
                   *(repr(float(col[j])) for col in (
                       cut.cutting_force, cut.interaction_force, cut.inertial_force,
                       cut.friction_force, speeds[0], speeds[1])),
                   PHASE_NAMES[phase] if phase < len(PHASE_NAMES) else str(phase),
                   repr(float(cut.tip_depth[j])), repr(float(cut.max_depth[j])),
                   repr(float(entry[j])), int(cut.puncture_detected[j]),
                   int(cut.puncture_count[j]), repr(float(cut.estimate_age[j])),
                   int(cut.estimate_stale[j])]
            if truth is not None:
                sample = truth.get(int(wrench_ns[j]))
                if sample is None:
                    row += [''] * (len(TRUTH_COLUMNS) + 1)
                else:
                    row += [repr(float(getattr(sample, name))) for name, _ in TRUTH_COLUMNS]
                    tp = int(sample.phase)  # type: ignore[attr-defined]
                    row.append(PHASE_NAMES[tp] if tp < len(PHASE_NAMES) else str(tp))
            writer.writerow(row)


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector (the run builds ~10^5 acyclic objects at a time)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def process(args: argparse.Namespace) -> int:
    """Run the tool; returns the exit code."""
    return _process(args)


def check_input(args: argparse.Namespace) -> None:
    """Refuse, before anything is written, a bag with no messages or without the inputs.

    Raises:
        bagio.BagError: Naming the bag, what is missing and what the bag has.

    """
    listed = process_stream.listed_topics(Path(args.input_bag))
    if listed is None:
        with bagio.BagReader(args.input_bag) as reader:
            listed = reader.message_count, {t: i.typename for t, i in reader.topics.items()}
    count, topics = listed
    if count == 0:
        raise bagio.BagError(f'{args.input_bag}: the bag has no messages')
    missing = [t for t in (args.joint_topic, args.wrench_topic) if t not in topics]
    if missing:
        have = ', '.join(f'{t} ({kind})' for t, kind in sorted(topics.items()))
        raise bagio.BagError(f'{args.input_bag}: no topic {", ".join(missing)} (topics: '
                             f'{have or "none"})')


def _process(args: argparse.Namespace) -> int:
    begun = time.monotonic()
    progress = _Progress(args.quiet)
    configs = load_configs(args.params_file)
    output = Path(args.output_bag)
    if output.exists() and not args.overwrite:
        raise bagio.BagError(f'{output}: output exists (use --overwrite to replace it)')
    check_csv_path(args.csv, args.overwrite)
    check_input(args)
    load_kernels()
    started = time.monotonic()
    startup = started - begun
    zero_lag = False if args.causal else None
    try:
        if args.csv:  # the CSV joins truth and velocity to each row: the whole recording
            raise process_stream.UnstreamableError('--csv')
        method = velocity_method(configs, zero_lag)
        if configs.friction.contact_mode == 'detected' and not method.startswith('zero_lag'):
            # the papers' set-up, kept on the per-sample pipeline its recorded outputs came from
            raise process_stream.UnstreamableError('detected contact mode, causal velocity')
        totals = process_stream.process(
            Path(args.input_bag), output, configs, joint_topic=args.joint_topic,
            wrench_topic=args.wrench_topic, namespace=args.namespace,
            progress=lambda done, total: progress.show('chunks', done, total),
            custom_data={VELOCITY_KEY: method}, zero_lag=method.startswith('zero_lag'))
    except process_stream.UnstreamableError:
        with _gc_paused():  # the whole recording: ~10^5 acyclic objects at a time
            return _process_whole(args, started, startup, progress, configs, output)
    seconds = totals.seconds
    _summary(started, startup, totals.joint_samples, totals.wrench_samples, totals.counts,
             ((totals.last_stamp or 0) - (totals.first_stamp or 0)) * 1e-9,
             (seconds['read'], seconds['estimate'], seconds['write']), output, totals.dropped)
    return 0


def _summary(started: float, startup: float, joints: int, wrenches: int,
             counts: dict[str, int], span: float, stages: tuple[float, float, float],
             output: Path, dropped: int) -> None:
    elapsed = time.monotonic() - started
    total = startup + elapsed
    print(f'process_bag: {joints} joint samples, {wrenches} wrench samples -> '
          + ', '.join(f'{n} {name}' for name, n in counts.items())
          + f' in {total:.2f} s ({span / total:.0f}x real time; start-up {startup:.2f} s '
          f'({jit.BACKEND} kernels), then {span / elapsed:.0f}x: read {stages[0]:.2f} s, '
          f'estimate {stages[1]:.2f} s, write {stages[2]:.2f} s) -> {output}')
    if dropped:
        print(f'process_bag: {dropped} samples dropped (non-finite, repeated stamps or no '
              'estimate); see the estimate topics for the rest', file=sys.stderr)


def _process_whole(args: argparse.Namespace, started: float, startup: float,
                   progress: _Progress,
                   configs: Configs, output: Path) -> int:
    """The whole recording in memory: any bag (sqlite3, split, replaced topics...)."""
    with bagio.BagReader(args.input_bag, on_warning=lambda text: print(
            f'process_bag: warning: {text}', file=sys.stderr)) as reader:
        missing = [t for t in (args.joint_topic, args.wrench_topic) if t not in reader.topics]
        if missing:
            raise bagio.BagError(f'{args.input_bag}: no topic {", ".join(missing)} (topics: '
                                 f'{", ".join(sorted(reader.topics)) or "none"})')
        topics = dict(reader.topics)
        inputs, arrays, joint_frame, wrench_frame = _read(
            reader, args.joint_topic, args.wrench_topic, configs.observer.joint, progress)
        truth = (csv_truth(reader, inputs, f'{args.namespace.rstrip("/")}/sim/truth')
                 if args.csv else None)
    if arrays['joint_stamp_ns'].size == 0:
        raise bagio.BagError(f'{args.input_bag}: {args.joint_topic} has no joint '
                             f'{configs.observer.joint!r}')
    t_read = time.monotonic()
    zero_lag = False if args.causal else None
    est = estimate(configs, arrays['joint_stamp_ns'] * 1e-9, arrays['joint_position'],
                   arrays['wrench_stamp_ns'] * 1e-9, arrays['force_z'], zero_lag=zero_lag)
    streams = _estimate_streams(configs, est, arrays, (joint_frame, wrench_frame),
                                args.namespace)
    t_estimate = time.monotonic()
    replaced = set(streams) & set(topics)
    if replaced:
        print(f'process_bag: replacing input topics {", ".join(sorted(replaced))}',
              file=sys.stderr)
    total = len(inputs) + sum(len(s[2]) for s in streams.values())
    specs = []
    for name, info in topics.items():
        if name not in replaced:
            specs.append((name, info.typename,
                          [bagio.normalize_qos(p) for p in (info.qos or [{}])],
                          info.msgdef or bagio.message_definition(info.typename),
                          info.type_hash or bagio.type_hash(info.typename)))
    for name, (typename, _, _) in streams.items():
        specs.append((name, typename, [bagio.normalize_qos(ESTIMATE_QOS)],
                      bagio.message_definition(typename), bagio.type_hash(typename)))
    progress.show('writing', 0, total)
    names, index, times, datas = _merged_columns(inputs, replaced, streams)
    process_stream.write_bag(output, specs, names, index, times, datas,
                             {VELOCITY_KEY: velocity_method(configs, zero_lag)})
    progress.show('writing', total, total)
    if args.csv:
        write_csv(args.csv, est, arrays, truth)
    span = (arrays['joint_stamp_ns'][-1] - arrays['joint_stamp_ns'][0]) * 1e-9
    counts = {name: len(s[2]) for name, s in streams.items()}
    dropped = int((~est.joint_valid).sum()) + int((~est.cutting.valid).sum())
    stages = (t_read - started, t_estimate - t_read, time.monotonic() - t_estimate)
    _summary(started, startup, int(arrays['joint_stamp_ns'].size),
             int(arrays['wrench_stamp_ns'].size), counts, span, stages, output, dropped)
    return 0


def process_one(bag: Path, out_dir: Path, options: dict[str, Any]) -> str:
    """Process one bag of a batch into ``out_dir/<bag name>``; returns its summary line(s).

    Raises:
        batch.BagFailedError: The bag cannot be processed (the one-line reason).

    """
    name = batch.bag_name(bag)
    csv_dir = options.get('csv')
    args = argparse.Namespace(**{**options, 'input_bag': str(bag),
                                 'output_bag': str(out_dir / name), 'quiet': True,
                                 'csv': str(Path(csv_dir) / f'{name}.csv') if csv_dir else None})
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            process(args)
    except (bagio.BagError, ConfigError, OSError) as exc:
        raise batch.BagFailedError(str(exc)) from None
    return (out.getvalue() + err.getvalue()).strip()


def _batch(args: argparse.Namespace, bags: list[Path]) -> int:
    out_dir = Path(args.output_bag)
    if args.workers is not None and args.workers < 1:
        raise batch.BatchError('--workers must be at least 1')
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.csv:
        Path(args.csv).mkdir(parents=True, exist_ok=True)
    options = {k: v for k, v in vars(args).items()
               if k not in ('input_bag', 'output_bag', 'workers', 'scheduler')}
    outcomes = batch.run_bags(process_one, bags, out_dir, options, workers=args.workers,
                              scheduler=args.scheduler, quiet=args.quiet, label='process_bag')
    failed = [o for o in outcomes if not o.ok]
    for outcome in outcomes:
        if outcome.ok:
            print(outcome.value)
        else:
            print(f'process_bag: error: {outcome.name}: {outcome.error}', file=sys.stderr)
    print(f'process_bag: {len(outcomes)} bags, {len(outcomes) - len(failed)} done, '
          f'{len(failed)} failed' + (f' ({", ".join(o.name for o in failed)})' if failed
                                     else '') + f' -> {out_dir}')
    return 2 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator process_bag``."""
    args = _parser().parse_args(argv)
    paths = [Path(p) for p in args.input_bag]
    try:
        if len(paths) > 1 or (paths[0].is_dir() and not batch.is_bag(paths[0])
                              and any(batch.is_bag(p) for p in paths[0].iterdir())):
            return _batch(args, batch.find_bags(paths))
        args.input_bag = str(paths[0])
        return process(args)
    except (bagio.BagError, ConfigError, OSError, batch.BatchError) as exc:
        print(f'process_bag: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
