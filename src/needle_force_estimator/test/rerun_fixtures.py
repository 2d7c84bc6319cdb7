"""Test fixtures of the Rerun views: a synthetic insertion, a bag of it, a blueprint reader.

Not part of the package: the tests, the benchmark and nothing else use them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from rerun.chunk import RrdReader

from needle_force_estimator.rerun.decode import _FIELDS, DEFAULT_NAMESPACE, TOPICS, topic_name

_JOINTS: tuple[str, ...] = (
    'rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion',
)
_INSERTION = 2


#: The synthetic run's spin: 2 rev/s of the 18 G needle (0.635 mm radius).
SPIN_RATE = 4.0 * np.pi
SPIN_RADIUS = 0.635e-3
SPIN_SLIP = SPIN_RATE * SPIN_RADIUS

def synthetic_run(
    duration: float = 10.0,
    *,
    joint_rate: float = 1000.0,
    wrench_rate: float = 200.0,
    surface_offset: float = 0.01,
    start: float = 0.0,
) -> dict[str, dict[str, np.ndarray]]:
    """Make a plausible insertion as plain arrays, for tests, benchmarks and demos.

    The needle advances at 5 mm/s (sinusoidally modulated) from the RCM, enters tissue at
    ``surface_offset``, punctures once, and retracts over the last fifth. Values are shaped like
    the contract's messages, not physically exact.

    Args:
        duration: Run length [s].
        joint_rate: Joint state / velocity / friction rate [Hz].
        wrench_rate: Wrench / cutting / truth rate [Hz].
        surface_offset: RCM -> tissue surface along the needle [m].
        start: First stamp [s] (e.g. a Unix time to test timestamp timelines).

    Returns:
        ``{source: {field: array}}`` with the keys of `SOURCE_ENTITIES`, each with ``stamps``
        [s] and ``log_times_ns`` plus the fields of the matching ``log_*_batch`` method.

    """
    def insertion(t: np.ndarray) -> np.ndarray:
        t_back = 0.8 * duration
        forward = 5e-3 * t + 1e-3 * np.sin(2 * np.pi * 0.5 * t)
        peak = 5e-3 * t_back + 1e-3 * np.sin(2 * np.pi * 0.5 * t_back)
        return np.where(t < t_back, forward, peak - 5e-3 * (t - t_back))

    def log_ns(t: np.ndarray) -> np.ndarray:
        return ((start + t + 2e-4) * 1e9).astype(np.int64)

    tj = np.arange(int(round(duration * joint_rate))) / joint_rate
    tw = np.arange(int(round(duration * wrench_rate))) / wrench_rate
    q = insertion(tj)
    v = np.gradient(q, tj)
    a = np.gradient(v, tj)
    positions = np.zeros((len(tj), len(_JOINTS)))
    positions[:, 0] = 0.05 * np.sin(2 * np.pi * 0.1 * tj)
    positions[:, 1] = 0.1
    positions[:, _INSERTION] = q
    positions[:, 3] = 0.5 * tj
    depth_j = q - surface_offset
    contact_j = np.clip(depth_j, 0.0, None)
    vs = 0.8 * v
    friction = np.tanh(vs / 1e-3) * (0.2 + 10.0 * contact_j)
    qw = insertion(tw)
    vw = np.interp(tw, tj, v)
    aw = np.interp(tw, tj, a)
    depth_w = qw - surface_offset
    contact_w = np.clip(depth_w, 0.0, None)
    fric_w = np.interp(tw, tj, friction)
    max_depth = np.maximum.accumulate(depth_w)
    cutting = np.where((depth_w > 0) & (depth_w >= max_depth) & (vw > 0), 0.6, 0.0)
    puncture = np.where((depth_w > -2e-3) & (depth_w < 0) & (vw > 0), 200.0 * (depth_w + 2e-3),
                        0.0)
    interaction = fric_w + cutting + puncture
    inertial = 0.05 * aw
    phase = np.select(
        [vw < 0, depth_w < -2e-3, depth_w < 0, cutting > 0],
        [4, 0, 1, 2], default=3).astype(np.int64)
    punct = np.zeros(len(tw), dtype=bool)
    entry = np.flatnonzero(np.diff((depth_w >= 0).astype(int)) > 0)
    punct[entry + 1] = True
    commanded = np.zeros((len(tw), len(_JOINTS)))  # the robot's reference, a step ahead
    commanded[:, _INSERTION] = insertion(tw + 5e-3)
    event = np.zeros(len(tw), dtype=np.int64)
    event[[0, len(tw) // 2, min(len(tw) // 2 + 10, len(tw) - 1)]] = (1, 2, 3)  # start, stop, end
    reason = np.where(np.arange(len(tw)) >= len(tw) // 2, 2, 0).astype(np.int64)  # PUNCTURE
    # a needle spinning at SPIN_RATE (radius SPIN_RADIUS): the shaft's friction torque
    spin_torque_j = SPIN_RADIUS * friction * SPIN_SLIP / np.hypot(vs, SPIN_SLIP)
    spin_torque_w = np.interp(tw, tj, spin_torque_j)
    rng = np.random.default_rng(0)
    torque = np.zeros((len(tw), 3))
    torque[:, 2] = spin_torque_w + rng.normal(0.0, 2e-5, len(tw))
    force = np.zeros((len(tw), 3))
    force[:, 2] = interaction + inertial + rng.normal(0.0, 0.01, len(tw))
    return {
        'joint_states': {'stamps': start + tj, 'log_times_ns': log_ns(tj),
                         'positions': positions},
        'wrench': {'stamps': start + tw, 'log_times_ns': log_ns(tw), 'force': force,
                   'torque': torque},
        'velocity': {'stamps': start + tj, 'log_times_ns': log_ns(tj), 'position': q,
                     'velocity_fast': v, 'velocity_slow': vs, 'acceleration': a},
        'friction': {'stamps': start + tj, 'log_times_ns': log_ns(tj), 'force': friction,
                     'bristle_state': 1e-5 * np.tanh(vs / 1e-3), 'contact_length': contact_j,
                     'normal_load': 1.0 + contact_j / 0.076, 'relative_velocity': vs,
                     'friction_torque': spin_torque_j,
                     'spin_velocity': np.full(tj.size, SPIN_SLIP)},
        'cutting_force': {'stamps': start + tw, 'log_times_ns': log_ns(tw),
                          'cutting_force': cutting, 'interaction_force': interaction,
                          'inertial_force': inertial, 'friction_force': fric_w, 'phase': phase,
                          'tip_depth': depth_w, 'puncture_detected': punct},
        'sim/truth': {'stamps': start + tw, 'log_times_ns': log_ns(tw), 'tip_depth': depth_w,
                      'needle_velocity': vw, 'needle_acceleration': aw,
                      'relative_velocity': 0.8 * vw, 'contact_length': contact_w,
                      'friction_force': fric_w, 'cutting_force': cutting,
                      'puncture_force': puncture, 'interaction_force': interaction,
                      'inertial_force': inertial, 'phase': phase,
                      'friction_torque': spin_torque_w,
                      'needle_spin_rate': np.full(tw.size, SPIN_RATE)},
        'joint_commands': {'stamps': start + tw, 'log_times_ns': log_ns(tw),
                           'positions': commanded},
        'insertion/status': {'stamps': start + tw, 'log_times_ns': log_ns(tw),
                             'commanded_velocity': np.where(reason == 0, 5e-3, 0.0),
                             'event': event, 'reason': reason},
    }


def write_run_bag(path: str | os.PathLike[str], run: dict[str, dict[str, np.ndarray]], *,
                  namespace: str = DEFAULT_NAMESPACE) -> None:
    """Write a run as `rerun_views.synthetic_run` returns it to a bag (tests, benchmarks, demos).

    Args:
        path: Bag directory to create.
        run: ``{source: {field: array}}`` (any subset of `TOPICS`' keys).
        namespace: Namespace of the topics.

    """
    from needle_force_estimator.bag import (
        BagWriter,
        make_header,
        make_message,
        needle_message,
        serialize,
    )

    def header(stamp: float) -> Any:
        return make_header(int(round(stamp * 1e9)))

    rows: list[tuple[int, str, bytes]] = []
    with BagWriter(path) as writer:
        for source, arrays in run.items():
            relative, typename = TOPICS[source]
            name = topic_name(namespace, relative)
            writer.add_topic(name, typename)
            for i, stamp in enumerate(arrays['stamps']):
                if source in ('joint_states', 'joint_commands'):
                    msg = make_message(typename, header=header(stamp), name=list(_JOINTS),
                                       position=[float(x) for x in arrays['positions'][i]])
                elif source == 'wrench':
                    f, tq = arrays['force'][i], arrays['torque'][i]
                    msg = make_message(typename, header=header(stamp), wrench={
                        'force': dict(zip('xyz', map(float, f), strict=True)),
                        'torque': dict(zip('xyz', map(float, tq), strict=True))})
                else:
                    values = {k: arrays[k][i].item() for k in _FIELDS[source]}
                    if source == 'velocity':
                        values['joint'] = 'needle_insertion'
                    if source == 'friction':
                        values['model'] = 'III-B'
                    msg = needle_message(typename.rsplit('/', 1)[1],
                                         stamp_ns=int(round(stamp * 1e9)), **values)
                rows.append((int(arrays['log_times_ns'][i]), name,
                             serialize(msg, typename)))
        rows.sort(key=lambda r: r[0])
        for log_ns, name, data in rows:
            writer.write(name, log_ns, data)


def read_blueprint(path: Path) -> dict[str, object]:
    """The blueprint stored in a .rrd: views by name (class, origin, queries, time axis link),
    the panels' states and the containers' kinds."""
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert len(stores) == 1, stores
    parts: dict[str, dict[str, object]] = {}
    for chunk in reader.stream(store=stores[0]):
        batch = chunk.to_record_batch()
        values = {n.split(':', 1)[1]: batch.column(i).to_pylist()[-1]
                  for i, n in enumerate(batch.schema.names) if ':' in n}
        parts.setdefault(chunk.entity_path, {}).update(values)
    views: dict[str, dict[str, object]] = {}
    for entity, values in parts.items():
        if entity.count('/') == 2 and entity.startswith('/view/'):
            link = parts.get(f'{entity}/TimeAxis', {}).get('link')
            views[values['display_name'][0]] = {
                'class': values['class_identifier'][0],
                'origin': values['space_origin'][0],
                'queries': tuple(parts.get(f'{entity}/ViewContents', {}).get('query', [])),
                'time_link': None if link is None else link[0],
            }
    panels = {e.strip('/'): v['state'][0] for e, v in parts.items() if e.endswith('_panel')}
    containers = sorted(v['container_kind'][0] for e, v in parts.items()
                        if e.startswith('/container/'))
    return {'views': views, 'panels': panels, 'containers': containers}
