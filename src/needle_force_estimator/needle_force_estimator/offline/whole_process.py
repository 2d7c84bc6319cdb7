"""process_bag's whole-recording path: the bag read into memory, estimated at once, written.

Any bag takes it (sqlite3, split or compressed MCAP, replaced topics); the workflow
(:mod:`.workflow`) sends a bag here when the CSV is wanted (it joins truth and velocity to each
row), in the ``detected`` contact mode with the causal velocity (the papers' set-up, kept on the
per-sample pipeline its recorded outputs came from), and when the streamed path
(:mod:`.process`) refuses the bag. The output holds every input topic (copied byte for byte,
with its QoS and definition) plus the three estimate topics, merged in log-time order.
"""

from __future__ import annotations

import contextlib
import csv
import gc
import heapq
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..bag import (
    BagError,
    BagMessage,
    BagReader,
    joint_state_parser,
    message_definition,
    normalize_qos,
    parse_wrench,
    type_hash,
)
from ..codec.estimate_cdr import encode
from ..core.friction_config import ROTATION_JOINT
from .process import ESTIMATE_QOS, write_bag
from .whole_bag import TISSUE_CHOICE_KEY, Configs, Estimates, estimate

__all__ = ['PHASE_NAMES', 'TRUTH_COLUMNS', 'Progress', 'WholeRun', 'check_csv_path', 'csv_truth',
           'gc_paused', 'process_whole', 'write_csv']

#: Progress callback: (stage, done, total).
Progress = Callable[[str, int, int], None]


class WholeRun(NamedTuple):
    """What a whole-recording run did, for its summary line.

    Attributes:
        joint_samples: Joint samples read.
        wrench_samples: Wrench samples read.
        counts: Estimate topic -> messages written.
        span: Stamp span of the joint samples [s].
        stages: Read, estimate and write times [s].
        dropped: Samples without an estimate (non-finite, repeated stamps, no estimate).

    """

    joint_samples: int
    wrench_samples: int
    counts: dict[str, int]
    span: float
    stages: tuple[float, float, float]
    dropped: int


def _read(reader: BagReader, joint_topic: str, wrench_topic: str, joint: str,
          progress: Progress) -> tuple[list[BagMessage], dict[str, np.ndarray], str, str]:
    """One pass over the bag: keep every message, parse joint states and wrenches."""
    total = reader.message_count
    progress('reading', 0, total)
    messages = reader.read_all()
    progress('reading', total, total)
    parse_joint = joint_state_parser(joint)
    parse_rotation = joint_state_parser(ROTATION_JOINT)
    frames = {'joint': '', 'wrench': ''}
    try:
        joints = [m for m in messages if m.topic == joint_topic]
        parsed_joints = [parse_joint(m.data) for m in joints]
        # the rotation joint of the same messages (a spinning needle), NaN where absent
        rotations = [(parse_rotation(m.data) if p is not None else None) or (0, np.nan)
                     for m, p in zip(joints, parsed_joints, strict=True)]
        wrenches = [m for m in messages if m.topic == wrench_topic]
        parsed_wrenches = [parse_wrench(m.data) for m in wrenches]
    except BagError:
        # The first bad message in log order raises, as the message-by-message pass did.
        for msg in messages:
            if msg.topic == joint_topic:
                parse_joint(msg.data)
            elif msg.topic == wrench_topic:
                parse_wrench(msg.data)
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
              'joint_rotation': np.array([r[1] for r, p in zip(rotations, parsed_joints,
                                                                strict=True) if p is not None],
                                         dtype=np.float64),
              'wrench_stamp_ns': np.array([p[0] for p in parsed_wrenches], dtype=np.int64),
              'force_z': np.array([p[1][2] for p in parsed_wrenches], dtype=np.float64),
              'torque_z': np.array([p[1][5] for p in parsed_wrenches], dtype=np.float64),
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
        'relative_velocity': fr.relative_velocity[fr_ok], 'force_std': fr.force_std[fr_ok],
        'friction_torque': fr.friction_torque[fr_ok], 'spin_velocity': fr.spin_velocity[fr_ok]},
        stamps[fr_ok],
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
        'estimate_age': cut.estimate_age[c_ok], 'estimate_stale': cut.estimate_stale[c_ok],
        'friction_force_std': cut.friction_force_std[c_ok],
        'cutting_force_std': cut.cutting_force_std[c_ok]},
        arrays['wrench_stamp_ns'][c_ok], {'frame_id': frames[1]})
    ns = namespace.rstrip('/')
    return {f'{ns}/velocity': ('needle_msgs/msg/VelocityEstimate', logs, velocity),
            f'{ns}/friction': ('needle_msgs/msg/FrictionEstimate', logs[fr_ok], friction),
            f'{ns}/cutting_force': ('needle_msgs/msg/CuttingForce',
                                    arrays['wrench_log_ns'][c_ok], cutting)}


def _merged(inputs: list[BagMessage], replaced: set[str],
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


def _merged_columns(inputs: list[BagMessage], replaced: set[str],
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
                 ('relative_velocity', 'm/s'), ('contact_length', 'm'), ('friction_torque', 'N m'),
                 ('needle_spin_rate', 'rad/s'))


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


def csv_truth(reader: BagReader, inputs: list[BagMessage], topic: str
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
             'estimate_stale', 'friction_force_std [N]', 'cutting_force_std [N]',
             'torque_z [N m]', 'friction_torque [N m]', 'spin_velocity [m/s]']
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
    # the friction's torque and spin at the wrench stamps (as the velocities)
    fr_ok = est.friction_valid
    friction_t = joint_t[fr_ok] if joint_t.size else joint_t
    spins = [np.interp(stamps, friction_t, np.asarray(column)[fr_ok]) if friction_t.size
             else np.full(stamps.size, np.nan)
             for column in (est.friction.friction_torque, est.friction.spin_velocity)]
    torque_z = arrays.get('torque_z', np.full(stamps.size, np.nan))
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
                   int(cut.estimate_stale[j]), repr(float(cut.friction_force_std[j])),
                   repr(float(cut.cutting_force_std[j])), repr(float(torque_z[j])),
                   repr(float(spins[0][j])), repr(float(spins[1][j]))]
            if truth is not None:
                sample = truth.get(int(wrench_ns[j]))
                if sample is None:
                    row += [''] * (len(TRUTH_COLUMNS) + 1)
                else:
                    row += [repr(float(getattr(sample, name, np.nan)))
                            for name, _ in TRUTH_COLUMNS]
                    tp = int(sample.phase)  # type: ignore[attr-defined]
                    row.append(PHASE_NAMES[tp] if tp < len(PHASE_NAMES) else str(tp))
            writer.writerow(row)


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector (the run builds ~10^5 acyclic objects at a time)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()



def process_whole(input_bag: str, output: Path, configs: Configs, *, joint_topic: str,
                  wrench_topic: str, namespace: str, csv_path: str | None, zero_lag: bool,
                  custom_data: dict[str, str], progress: Progress, started: float) -> WholeRun:
    """The whole recording in memory: any bag (sqlite3, split, replaced topics...).

    Args:
        input_bag: The bag.
        output: The output bag directory (must not exist).
        configs: The stages' parameters.
        joint_topic: ``sensor_msgs/JointState`` topic in the bag.
        wrench_topic: ``geometry_msgs/WrenchStamped`` topic in the bag.
        namespace: Namespace of the estimate topics.
        csv_path: Also write one row per wrench sample to this CSV file; None: no CSV.
        zero_lag: The zero-lag velocity instead of the causal one.
        custom_data: The output's ``metadata.yaml`` custom data.
        progress: Called with (stage, done, total).
        started: ``time.monotonic()`` when the estimation began (the stage times count from it).

    Raises:
        BagError: An unreadable bag or one without the inputs.

    """
    with BagReader(input_bag, on_warning=lambda text: print(
            f'process_bag: warning: {text}', file=sys.stderr)) as reader:
        missing = [t for t in (joint_topic, wrench_topic) if t not in reader.topics]
        if missing:
            raise BagError(f'{input_bag}: no topic {", ".join(missing)} (topics: '
                           f'{", ".join(sorted(reader.topics)) or "none"})')
        topics = dict(reader.topics)
        inputs, arrays, joint_frame, wrench_frame = _read(
            reader, joint_topic, wrench_topic, configs.observer.joint, progress)
        truth = (csv_truth(reader, inputs, f'{namespace.rstrip("/")}/sim/truth')
                 if csv_path else None)
    if arrays['joint_stamp_ns'].size == 0:
        raise BagError(f'{input_bag}: {joint_topic} has no joint '
                       f'{configs.observer.joint!r}')
    t_read = time.monotonic()
    est = estimate(configs, arrays['joint_stamp_ns'] * 1e-9, arrays['joint_position'],
                   arrays['wrench_stamp_ns'] * 1e-9, arrays['force_z'], zero_lag=zero_lag,
                   rotation=arrays['joint_rotation'], torque_z=arrays['torque_z'])
    streams = _estimate_streams(configs, est, arrays, (joint_frame, wrench_frame),
                                namespace)
    if est.tissue_choice:
        custom_data[TISSUE_CHOICE_KEY] = est.tissue_choice  # the caller's summary says it too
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
                          [normalize_qos(p) for p in (info.qos or [{}])],
                          info.msgdef or message_definition(info.typename),
                          info.type_hash or type_hash(info.typename)))
    for name, (typename, _, _) in streams.items():
        specs.append((name, typename, [normalize_qos(ESTIMATE_QOS)],
                      message_definition(typename), type_hash(typename)))
    progress('writing', 0, total)
    names, index, times, datas = _merged_columns(inputs, replaced, streams)
    write_bag(output, specs, names, index, times, datas, custom_data)
    progress('writing', total, total)
    if csv_path:
        write_csv(csv_path, est, arrays, truth)
    span = (arrays['joint_stamp_ns'][-1] - arrays['joint_stamp_ns'][0]) * 1e-9
    counts = {name: len(s[2]) for name, s in streams.items()}
    dropped = int((~est.joint_valid).sum()) + int((~est.cutting.valid).sum())
    stages = (t_read - started, t_estimate - t_read, time.monotonic() - t_estimate)
    return WholeRun(int(arrays['joint_stamp_ns'].size), int(arrays['wrench_stamp_ns'].size),
                    counts, span, stages, dropped)
