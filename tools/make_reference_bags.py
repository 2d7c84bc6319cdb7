#!/usr/bin/env python3
"""Regenerate the published reference bags under ``bags/<name>/`` bit-identically.

Usage (from the repository root)::

    source env.sh && python tools/make_reference_bags.py [--out bags] [name ...]

Each bag is what ``ros2 bag record`` would store from a live ``robot_sim`` run with
``use_sim_time:=true``, but produced offline: the simulator core (:class:`Simulator`) runs the
profile with ``run(record=True)`` -- no ROS process, no DDS -- and the messages are written with
:class:`needle_force_estimator.bag.BagWriter` (rosbag2 MCAP layout, zstd chunks). The message
layout copies ``needle_robot_sim.sim_node``:

- ``/needle/joint_states`` (sensor_msgs/JointState, 1 kHz): ``name = JOINT_NAMES``, encoder
  positions only, ``frame_id ''``;
- ``/needle/wrench`` (geometry_msgs/WrenchStamped, frame ``ft_sensor``), ``/needle/sim/truth``
  (needle_msgs/InsertionTruth, frame ``ft_sensor``), ``/needle/tip_pose``
  (geometry_msgs/PoseStamped, frame ``rcm``) and ``/clock`` (rosgraph_msgs/Clock), at every
  wrench sample (200 Hz);
- header stamps = simulated time from 0 (the first sample is at ``dt``); log time = publish time
  = the same simulated time; per step the order is joint state, clock, wrench, truth, pose (the
  node's publish order);
- QoS as the node offers it: reliable, volatile, keep_last 100 for joint_states, wrench and
  sim/truth; keep_last 10 for tip_pose and /clock.

Nothing in the output depends on the wall clock: BagWriter stores only log times (starting time,
duration) and the fixed ``custom_data`` below, the simulator's noise comes from ``seed``, and
zstd output is a function of its input. The bags made before InsertionTruth gained its spin fields
(``truth_version`` 1) are written with the definition they were recorded with (today's, cut after
``saturated``: :func:`truth_v1`), so they too regenerate bit-identically. Messages are encoded
column-wise with fixed-layout CDR
(:func:`encode_columns`, layouts derived from the definitions by ``bag.cdr.derive``);
``tests/test_reference_bags.py`` checks it against ``bag.serialize``.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
for _pkg in ('needle_robot_sim', 'needle_force_estimator'):
    if str(ROOT / 'src' / _pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / 'src' / _pkg))

from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from needle_force_estimator.bag import BagWriter  # noqa: E402
from needle_force_estimator.bag.cdr import Layout, compile_layout, derive  # noqa: E402
from needle_force_estimator.bag.cdr import encode_columns as _encode_columns  # noqa: E402
from needle_force_estimator.bag.definitions import message_definition  # noqa: E402
from needle_robot_sim.kinematics import JOINT_NAMES  # noqa: E402
from needle_robot_sim.simulator import Simulator, load_preset  # noqa: E402

DEFAULT_OUT = ROOT / 'bags'

# ------------------------------------------------------------------------------------- topics
JOINT_TOPIC = '/needle/joint_states'
WRENCH_TOPIC = '/needle/wrench'
TRUTH_TOPIC = '/needle/sim/truth'
POSE_TOPIC = '/needle/tip_pose'
CLOCK_TOPIC = '/clock'

JOINT_TYPE = 'sensor_msgs/msg/JointState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
TRUTH_TYPE = 'needle_msgs/msg/InsertionTruth'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

FT_FRAME = 'ft_sensor'
BASE_FRAME = 'rcm'

#: Offered QoS of robot_sim's publishers (sim_node: QoSProfile(depth=100, RELIABLE) for the
#: sensor topics, depth 10 for tip_pose and /clock).
SENSOR_QOS: dict[str, Any] = {'history': 'keep_last', 'depth': 100, 'reliability': 'reliable',
                              'durability': 'volatile'}
DEFAULT_QOS: dict[str, Any] = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
                               'durability': 'volatile'}

TOPICS: tuple[tuple[str, str, Mapping[str, Any]], ...] = (
    (JOINT_TOPIC, JOINT_TYPE, SENSOR_QOS),
    (WRENCH_TOPIC, WRENCH_TYPE, SENSOR_QOS),
    (TRUTH_TOPIC, TRUTH_TYPE, SENSOR_QOS),
    (POSE_TOPIC, POSE_TYPE, DEFAULT_QOS),
    (CLOCK_TOPIC, CLOCK_TYPE, DEFAULT_QOS),
)

#: InsertionTruth's float64 fields in message order (as sim_node.TRUTH_MESSAGE_FIELDS) up to
#: ``max_depth``, and those after ``saturated`` (the spin's).
TRUTH_FLOATS = ('tip_depth', 'needle_velocity', 'needle_acceleration', 'tissue_velocity',
                'relative_velocity', 'contact_length', 'friction_force', 'cutting_force',
                'puncture_force', 'interaction_force', 'inertial_force')
TRUTH_SPIN_FLOATS = ('tangential_friction_force', 'friction_torque', 'needle_spin_rate')
#: The last field of InsertionTruth as first published: the bags made before the spin fields
#: were appended (truth_version 1) carry the definition up to it, and are made so again.
TRUTH_V1_LAST = 'saturated'

# ------------------------------------------------------------------ fixed-layout CDR encoding
# Layouts derived from the message definitions (needle_force_estimator.bag.cdr), given the
# node's constant strings and sequence lengths.
LAYOUTS: dict[str, Layout] = {
    JOINT_TYPE: derive(JOINT_TYPE, strings={'frame_id': '', 'name': tuple(JOINT_NAMES)},
                       counts={'position': len(JOINT_NAMES)}),
    WRENCH_TYPE: derive(WRENCH_TYPE, strings={'frame_id': FT_FRAME}),
    TRUTH_TYPE: derive(TRUTH_TYPE, strings={'frame_id': FT_FRAME}),
    POSE_TYPE: derive(POSE_TYPE, strings={'frame_id': BASE_FRAME}),
    CLOCK_TYPE: derive(CLOCK_TYPE, stamp='clock'),
}


def truth_v1() -> tuple[Layout, str, str]:
    """InsertionTruth as first published: its layout, ``ros2msg`` schema text and RIHS01 hash.

    The definition is today's cut after its ``bool saturated`` line (fields are only ever
    appended), so the bags recorded with it are made bit-identically again.
    """
    layout = LAYOUTS[TRUTH_TYPE]
    names = [name for name, _, _ in layout]
    v1_layout = layout[:names.index(TRUTH_V1_LAST) + 1]
    full = message_definition(TRUTH_TYPE)
    top, sep, deps = full.partition('\n' + '=' * 80 + '\n')
    end = f'bool {TRUTH_V1_LAST}\n'
    v1_top = top[:top.index(end) + len(end)]
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(v1_top, TRUTH_TYPE))
    return v1_layout, v1_top + sep + deps, store.hash_rihs01(TRUTH_TYPE)


def _compile(layout: Layout) -> tuple[int, list[tuple[str, str, int]], list[tuple[int, bytes]]]:
    """Size, numeric offsets and constant runs of a layout (bag.cdr.compile_layout)."""
    return compile_layout(layout)


def encode_columns(typename: str, columns: Mapping[str, npt.ArrayLike],
                   stamps_ns: npt.ArrayLike) -> np.ndarray:
    """Encode n messages of one of :data:`LAYOUTS` into an ``(n, size)`` uint8 array."""
    return _encode_columns(LAYOUTS[typename], columns, stamps_ns)


# ------------------------------------------------------------------------------------ the set
@dataclass(frozen=True)
class BagSpec:
    """One reference bag.

    Attributes:
        name: Bag directory name under ``bags/``.
        scenario: What it shows (for the README).
        preset: needle_robot_sim preset (``config/<preset>.yaml``).
        seed: Simulator noise seed.
        overrides: Parameters over the preset (flat dotted names, SI).
        joint_decimation: Joint states every this many simulator steps (2: a 500 Hz robot
            from the 1 kHz physics).
        truth_version: InsertionTruth as first published (1: through ``saturated``, the bags
            made before the spin fields) or with the spin fields (2).

    """

    name: str
    scenario: str
    preset: str
    seed: int
    overrides: Mapping[str, Any] = field(default_factory=dict)
    joint_decimation: int = 1
    truth_version: int = 2

    def parameters(self) -> dict[str, Any]:
        """The simulator parameters: preset, then overrides, then the seed."""
        params = {**load_preset(self.preset), **dict(self.overrides), 'seed': self.seed}
        if params.get('profile.file'):  # relative to the repository (the bag names it so)
            params['profile.file'] = str(ROOT / params['profile.file'])
        return params


def _identification(case: int, preset: str, frequency: float, amplitude: float,
                    cycles: float) -> BagSpec:
    return BagSpec(
        f'identification_case{case}',
        f'identification, 002 Table 1 case {case}: {frequency:g} Hz, {amplitude * 1e3:g} mm, '
        f'{cycles:g} cycles, tip 50 mm beyond the far face',
        preset, case,
        {'profile': 'identification', 'profile.frequency': frequency,
         'profile.amplitude': amplitude, 'profile.cycles': cycles})


def _prediction(sequence: str, seed: int) -> BagSpec:
    first = 'insert' if sequence == 'solid' else 'retract'
    return BagSpec(
        f'prediction_{sequence}',
        f"prediction, 002 Fig. 7 '{sequence}' sequence ({first} first): 0.05 Hz, +-25 mm "
        'about 38 mm depth, 2 cycles',
        'gellan_a_needle_a', seed,
        {'profile': 'prediction', 'profile.sequence': sequence, 'profile.frequency': 0.05,
         'profile.amplitude': 0.025, 'profile.cycles': 2.0})


def _insert(label: str, speed: float, seed: int, *, retract: bool = True) -> BagSpec:
    end = 'retract at the same speed' if retract else 'no retraction (keeps the bag small)'
    return BagSpec(
        f'insert_{label}',
        f'insert-hold-retract, 003: {speed * 1e3:g} mm/s to 90 mm, 10 s hold, {end}',
        'porcine_liver', seed,
        {'profile': 'insert_hold_retract', 'profile.speed': speed, 'profile.depth': 0.09,
         'profile.hold_time': 10.0, 'profile.retract': retract})


#: The bags made before InsertionTruth gained the spin fields (truth_version 1), in
#: generation order.
_FIRST_SET: tuple[BagSpec, ...] = (
    _identification(1, 'gellan_a_needle_a', 0.05, 0.025, 2.0),
    _identification(2, 'gellan_a_needle_b', 0.08, 0.025, 2.0),
    _identification(3, 'gellan_b_needle_a', 0.02, 0.045, 1.5),
    _identification(4, 'gellan_b_needle_b', 0.05, 0.045, 2.0),
    BagSpec('identification_rigid',
            'identification motion as case 1 in a Gellan slab that does not move (tissue '
            'stiffness 100 kN/m: 10 um under 1 N): the tissue choice of the defaults',
            'gellan_a_needle_a', 15,
            {'profile': 'identification', 'profile.frequency': 0.05,
             'profile.amplitude': 0.025, 'profile.cycles': 2.0, 'tissue.stiffness': 1e5}),
    _prediction('solid', 5),
    _prediction('dashed', 6),
    _insert('1mm_s', 0.001016, 7, retract=False),
    _insert('12mm_s', 0.0127, 8),
    _insert('25mm_s', 0.0254, 9),
    BagSpec('velocity_modulated',
            'velocity-modulated insertion, 000: v = v0 + a w cos(w t), v0 5 mm/s, a 0.5 mm, '
            '2 Hz, 60 mm travel into fresh Gellan',
            'gellan_a_needle_a', 10,
            {'profile': 'velocity_modulated', 'profile.v0': 0.005,
             'profile.modulation_amplitude': 0.0005, 'profile.modulation_frequency': 2.0,
             'profile.travel': 0.06}),
    BagSpec('insert_12mm_s_500hz',
            'insert-hold-retract as insert_12mm_s on another robot: joint states at 500 Hz, '
            'wrench at 100 Hz, a 1 um insertion encoder',
            'porcine_liver', 12,
            {'profile': 'insert_hold_retract', 'profile.speed': 0.0127, 'profile.depth': 0.09,
             'profile.hold_time': 10.0, 'profile.retract': True, 'wrench_decimation': 10,
             'encoder.resolution': [7.853981633974482e-06, 7.853981633974482e-06, 1e-6,
                                    3.9269908169872414e-05, 1e-6]},
            joint_decimation=2),
    BagSpec('insert_dragged_500hz',
            'insert-hold-retract as insert_12mm_s_500hz on another robot and tissue, none of it '
            'tuned on: joint states at 500 Hz, wrench at 100 Hz, a 1 um encoder, a 30 g '
            'needle, the liver dragged between the grid points of the tissue bank (k 200 N/m, '
            'c 80 N s/m)',
            'porcine_liver', 18,
            {'profile': 'insert_hold_retract', 'profile.speed': 0.0127, 'profile.depth': 0.09,
             'profile.hold_time': 10.0, 'profile.retract': True, 'wrench_decimation': 10,
             'encoder.resolution': [7.853981633974482e-06, 7.853981633974482e-06, 1e-6,
                                    3.9269908169872414e-05, 1e-6],
             'needle.mass': 0.030, 'tissue.stiffness': 200.0, 'tissue.damping': 80.0},
            joint_decimation=2),
    BagSpec('insert_porcine_tissue',
            "insert-hold-retract into porcine tissue, 004 (the demo's profile): 5 mm/s to "
            '100 mm through the layer at 82 mm, 5 s hold, retract',
            'porcine_tissue', 14),
    BagSpec('insert_porcine_firm',
            'insert-hold-retract as insert_porcine_tissue into a firmer porcine tissue '
            '(tissue stiffness 8 kN/m, 20x the preset: the needle drags it 0.4 mm, not 8): '
            'the tissue choice of the defaults on an insertion',
            'porcine_tissue', 16, {'tissue.stiffness': 8000.0}),
    BagSpec('calibration_porcine_tissue',
            "calibration strokes in porcine tissue (the demo's): the needle in a track pierced "
            'to 75 mm, strokes between 35 and 65 mm at 2.5, 5 and 10 mm/s, no cutting '
            '(tools/profiles/calibration_porcine_tissue.yaml)',
            'porcine_tissue', 11,
            {'profile': 'waypoints', 'profile.interpolation': 'pchip',
             'profile.file': 'tools/profiles/calibration_porcine_tissue.yaml'}),
)


def _porcine_spin(label: str, what: str, spin: Mapping[str, Any]) -> BagSpec:
    return BagSpec(
        f'insert_porcine_{label}',
        f'insert-hold-retract into rigid porcine tissue, {what}: 12.7 mm/s to 100 mm through '
        'the layer at 82 mm, 5 s hold, retract; the 18 GA needle (r = 0.635 mm)',
        'porcine_tissue', 17,
        {'tissue.motion': False, 'profile.speed': 0.0127, **spin})


#: 000's velocity modulations on one insertion, with the same noise draws: linear, rotational
#: (a constant 2 rev/s: 8.0 mm/s of tangential slip beside 12.7 mm/s axial) and oscillatory
#: rotation (+-2 rev/s peak at 1 Hz, 000's slowest oscillation).
SPIN_SET: tuple[BagSpec, ...] = (
    _porcine_spin('rigid', 'no spin (000: linear)', {'profile.spin': 'none'}),
    _porcine_spin('spin', 'spinning at 2 rev/s (000: rotational)',
                  {'profile.spin': 'constant', 'profile.spin_rate': 4.0 * math.pi}),
    _porcine_spin('spin_oscillating', 'the spin oscillating at 1 Hz, 2 rev/s peak (000: '
                  'oscillatory rotation)',
                  {'profile.spin': 'oscillating', 'profile.spin_rate': 4.0 * math.pi,
                   'profile.spin_frequency': 1.0}),
)
#: The calibration strokes of calibration_porcine_tissue with the needle spinning: 000's
#: oscillatory rotation at its slowest frequency (1 Hz) and its slowest rate (60 rpm = 2 pi
#: rad/s peak: 4 mm/s of tangential slip at r = 0.635 mm beside the strokes' 2.5-10 mm/s), so
#: the torque.z it gives reverses every half second (its sensor bias does not: identify fits
#: the two apart) while the slip stays in the strokes' range (at 300 and 600 rpm, 20 and 40
#: mm/s, the spin dominates the slip and the fit trades mu_c against sigma2 and alpha: mu_c
#: went to its bound there).
SPIN_CALIBRATION = BagSpec(
    'calibration_porcine_spin',
    'calibration strokes as calibration_porcine_tissue with the needle spinning (000: '
    'oscillatory rotation, 1 Hz, 60 rpm peak); the 18 GA needle (r = 0.635 mm)',
    'porcine_tissue', 19,
    {'profile': 'waypoints', 'profile.interpolation': 'pchip',
     'profile.file': 'tools/profiles/calibration_porcine_tissue.yaml',
     'profile.spin': 'oscillating', 'profile.spin_rate': 2.0 * math.pi,
     'profile.spin_frequency': 1.0})
#: The reference set, in generation order.
BAGS: tuple[BagSpec, ...] = tuple(replace(spec, truth_version=1) for spec in _FIRST_SET) + (
    SPIN_SET) + (SPIN_CALIBRATION,)
BAGS_BY_NAME: dict[str, BagSpec] = {spec.name: spec for spec in BAGS}


# ---------------------------------------------------------------------------------- the writer
@dataclass(frozen=True)
class BagResult:
    """What :func:`make_bag` wrote.

    Attributes:
        name: Bag name.
        path: Bag directory.
        duration: Simulated duration [s] (the profile's).
        messages: Messages per topic.
        size: Bytes on disk (metadata.yaml and .mcap files).
        seconds: Wall-clock time to make it [s].

    """

    name: str
    path: Path
    duration: float
    messages: Mapping[str, int]
    size: int
    seconds: float

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(self.messages.values())


def _stamps_ns(times: np.ndarray) -> np.ndarray:
    # sim_node: int(round(rec.time[i] * 1e9)) (round half to even, as np.rint)
    return np.rint(np.asarray(times) * 1e9).astype(np.int64)


def encode_recording(rec: Any, decimation: int, truth_version: int = 2
                     ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The five topics of a :class:`Recording` started at step 0, as (stamps_ns, rows).

    ``truth_version`` 1 encodes InsertionTruth as first published (:func:`truth_v1`), 2 with the
    spin fields.
    """
    n = rec.time.shape[0]
    stamps = _stamps_ns(rec.time)
    joint = encode_columns(
        JOINT_TYPE, {f'position[{j}]': rec.joint_positions[:, j] for j in range(5)}, stamps)
    due = np.flatnonzero((np.arange(n) + 1) % decimation == 0)
    ws = stamps[due]
    wrench_cols = {f'wrench.{part}.{c}': rec.wrench[due, 3 * p + i]
                   for p, part in enumerate(('force', 'torque')) for i, c in enumerate('xyz')}
    truth_cols: dict[str, Any] = {name: rec.truth[name][due] for name in TRUTH_FLOATS}
    truth_cols['max_depth'] = rec.truth['max_depth'][due]
    truth_cols['phase'] = rec.truth['phase'][due].astype(np.int64)
    truth_cols['layer'] = rec.truth['layer'][due].astype(np.int64)
    truth_cols['saturated'] = rec.truth['saturated'][due] != 0.0
    if truth_version == 1:
        truth_rows = _encode_columns(truth_v1()[0], truth_cols, ws)
    else:
        truth_cols.update({name: rec.truth[name][due] for name in TRUTH_SPIN_FLOATS})
        truth_rows = encode_columns(TRUTH_TYPE, truth_cols, ws)
    pose_cols = {f'pose.position.{c}': rec.tip_position[due, i] for i, c in enumerate('xyz')}
    pose_cols.update({f'pose.orientation.{c}': rec.tip_quaternion[due, i]
                      for i, c in enumerate('xyzw')})
    return {
        JOINT_TOPIC: (stamps, joint),
        CLOCK_TOPIC: (ws, encode_columns(CLOCK_TYPE, {}, ws)),
        WRENCH_TOPIC: (ws, encode_columns(WRENCH_TYPE, wrench_cols, ws)),
        TRUTH_TOPIC: (ws, truth_rows),
        POSE_TOPIC: (ws, encode_columns(POSE_TYPE, pose_cols, ws)),
    }


def custom_data(spec: BagSpec) -> dict[str, str]:
    """The metadata ``custom_data`` of a reference bag (fixed strings only)."""
    return {
        'generator': 'tools/make_reference_bags.py',
        'scenario': spec.scenario,
        'preset': spec.preset,
        'seed': str(spec.seed),
        'overrides': ', '.join(f'{k}={v}' for k, v in spec.overrides.items()),
        **({'joint_decimation': str(spec.joint_decimation)} if spec.joint_decimation > 1
           else {}),
        'time_source': 'simulated time from 0 (as robot_sim with use_sim_time:=true)',
    }


def make_bag(spec: BagSpec | str, out_dir: str | Path = DEFAULT_OUT, *,
             overwrite: bool = True) -> BagResult:
    """Simulate one reference bag and write it to ``out_dir/<name>``.

    Args:
        spec: A :class:`BagSpec` or the name of one of :data:`BAGS`.
        out_dir: Parent directory.
        overwrite: Remove an existing bag of the same name first.

    Returns:
        What was written.

    """
    if isinstance(spec, str):
        spec = BAGS_BY_NAME[spec]
    started = time.perf_counter()
    path = Path(out_dir) / spec.name
    if path.exists():
        if not overwrite:
            raise FileExistsError(path)
        shutil.rmtree(path)
    sim = Simulator(spec.parameters())
    rec = sim.run(record=True)
    assert rec is not None and sim.done
    topics = encode_recording(rec, sim.config.wrench_decimation, spec.truth_version)
    path.parent.mkdir(parents=True, exist_ok=True)
    schemas: dict[str, dict[str, str]] = {}
    if spec.truth_version == 1:
        _, msgdef, type_hash = truth_v1()
        schemas[TRUTH_TOPIC] = {'msgdef': msgdef, 'type_hash_value': type_hash}
    with BagWriter(path, compression='zstd', custom_data=custom_data(spec)) as bag:
        handles = {name: bag.add_topic(name, typename, qos=qos, **schemas.get(name, {}))
                   for name, typename, qos in TOPICS}
        joint_stamps, joint_rows = topics[JOINT_TOPIC]
        joint_bytes = joint_rows.tobytes()
        jsize = joint_rows.shape[1]
        slow = [(handles[name], topics[name][1].tobytes(), topics[name][1].shape[1])
                for name in (CLOCK_TOPIC, WRENCH_TOPIC, TRUTH_TOPIC, POSE_TOPIC)]
        decimation = sim.config.wrench_decimation
        write = bag.write
        jh = handles[JOINT_TOPIC]
        w = 0
        jdec = spec.joint_decimation
        for i, stamp in enumerate(joint_stamps.tolist()):
            if (i + 1) % jdec == 0:
                write(jh, stamp, joint_bytes[i * jsize:(i + 1) * jsize])
            if (i + 1) % decimation:
                continue
            for handle, data, size in slow:  # the node's order: clock, wrench, truth, pose
                write(handle, stamp, data[w * size:(w + 1) * size])
            w += 1
        counts = bag.message_counts
    size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    return BagResult(spec.name, path, sim.duration, counts, size,
                     time.perf_counter() - started)


def set_table(out_dir: str | Path = DEFAULT_OUT) -> str:
    """The bags/README.md table of the set, from the specs and the bags on disk (Markdown)."""
    import yaml

    lines = ['| bag | scenario / profile | preset | seed | duration [s] | joint states / wrench '
             'samples | messages | size [MB] |', '|---|---|---|---|---|---|---|---|']
    total_s = total_n = total_b = 0.0
    for spec in BAGS:
        path = Path(out_dir) / spec.name
        meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        counts = {t['topic_metadata']['name']: t['message_count']
                  for t in meta['topics_with_message_count']}
        duration = meta['duration']['nanoseconds'] / 1e9 + (
            meta['starting_time']['nanoseconds_since_epoch'] / 1e9)
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        messages = sum(counts.values())
        lines.append(f'| `{spec.name}` | {spec.scenario} | `{spec.preset}` | {spec.seed} | '
                     f'{duration:.3f} | {counts[JOINT_TOPIC]} / {counts[WRENCH_TOPIC]} | '
                     f'{messages} | {size / 1e6:.2f} |')
        total_s, total_n, total_b = total_s + duration, total_n + messages, total_b + size
    lines.append(f'| **total** | | | | {total_s:.3f} | | {int(total_n)} | {total_b / 1e6:.2f} |')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: regenerate all (or the named) reference bags and print a summary."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('names', nargs='*', help=f'bags to make (default all: '
                        f'{", ".join(BAGS_BY_NAME)})')
    parser.add_argument('--out', default=str(DEFAULT_OUT), help='parent directory (bags/)')
    parser.add_argument('--table', action='store_true',
                        help="print bags/README.md's table of the set (from the bags on disk)")
    args = parser.parse_args(argv)
    if args.table:
        print(set_table(args.out))
        return 0
    unknown = [n for n in args.names if n not in BAGS_BY_NAME]
    if unknown:
        parser.error(f'unknown bag(s) {unknown}; known: {list(BAGS_BY_NAME)}')
    specs = [BAGS_BY_NAME[n] for n in args.names] if args.names else list(BAGS)
    started = time.perf_counter()
    results = []
    for k, spec in enumerate(specs, 1):
        print(f'[{k}/{len(specs)}] {spec.name}: {spec.preset}, seed {spec.seed} ...', flush=True)
        result = make_bag(spec, args.out)
        results.append(result)
        print(f'    {result.duration:.3f} s simulated, {result.message_count} messages, '
              f'{result.size / 1e6:.2f} MB in {result.seconds:.1f} s', flush=True)
    print(f'\n{"bag":<24} {"duration s":>10} {"messages":>9} {"size MB":>8} {"seconds":>8}')
    for r in results:
        print(f'{r.name:<24} {r.duration:>10.3f} {r.message_count:>9} {r.size / 1e6:>8.2f} '
              f'{r.seconds:>8.1f}')
    total = sum(r.size for r in results)
    print(f'{"total":<24} {sum(r.duration for r in results):>10.3f} '
          f'{sum(r.message_count for r in results):>9} {total / 1e6:>8.2f} '
          f'{time.perf_counter() - started:>8.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
