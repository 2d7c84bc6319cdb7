"""process_bag on a spinning insertion: the spin-aware friction end to end (bag in, bag out).

``insert_porcine_spin`` (2 rev/s, the 18 G needle) with the physical values and the needle's
radius: the output's FrictionEstimate carries the tangential slip and the predicted friction
torque, the CSV the measured and predicted torque, and the axial friction is far nearer the
truth than the spin-blind model's (the figures: benchmarks/accuracy.py --spin). Without the
CSV the run streams (the rotation joint decoded chunk by chunk) and writes the whole path's
estimates; with the torque as evidence (``torque_memory`` > 0) it takes the whole path.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from needle_force_estimator.bag import BagReader
from needle_force_estimator.cli import process_bag

ROOT = Path(__file__).resolve().parents[3]
BAG = ROOT / 'bags' / 'insert_porcine_spin'
PHYSICAL = ROOT / 'bags' / 'physical_porcine_tissue.yaml'
RADIUS = 0.635e-3
SPIN_RATE = 4.0 * math.pi  # the bag's constant spin [rad/s]
ESTIMATES = ('/needle/velocity', '/needle/friction', '/needle/cutting_force')
#: Largest difference between the paths' estimates [m, m/s, N, N m]: rounding.
TOLERANCE = 1e-12


def _run(tmp_path: Path, radius: float) -> tuple[dict[str, np.ndarray], list[dict[str, str]]]:
    params = tmp_path / f'spin_{radius}.yaml'
    params.write_text('/**/friction_estimator:\n  ros__parameters:\n'
                      f'    needle_radius: {radius!r}\n')
    out = tmp_path / f'out_{radius}'
    rows_path = tmp_path / f'rows_{radius}.csv'
    assert process_bag.main([str(BAG), str(out), '--quiet', '--params-file', str(PHYSICAL),
                             '--params-file', str(params), '--csv', str(rows_path)]) == 0
    with BagReader(out) as reader:
        decode = reader.decoder('needle_msgs/msg/FrictionEstimate')
        msgs = [decode(m.data) for m in reader.messages(['/needle/friction'])]
    fields = {name: np.array([getattr(m, name) for m in msgs])
              for name in ('force', 'friction_torque', 'spin_velocity', 'contact_length')}
    with open(rows_path, newline='') as handle:
        rows = list(csv.DictReader(handle))
    return fields, rows


def test_spin_aware_process_bag(tmp_path: Path) -> None:
    assert BAG.is_dir(), f'reference bag {BAG.name} missing'
    aware, rows = _run(tmp_path, RADIUS)
    blind, blind_rows = _run(tmp_path, 0.0)
    spinning = aware['contact_length'] > 0.01
    # omega r from the rotation encoder, the friction torque predicted while in contact
    assert np.median(aware['spin_velocity'][spinning]) == pytest.approx(SPIN_RATE * RADIUS,
                                                                        rel=1e-3)
    assert np.all(aware['friction_torque'][spinning] > 0.0)
    assert not np.any(blind['friction_torque']) and not np.any(blind['spin_velocity'])

    def friction_rmse(table: list[dict[str, str]]) -> float:
        error = [float(r['friction_force [N]']) - float(r['truth_friction_force [N]'])
                 for r in table]
        return float(np.sqrt(np.mean(np.square(error))))

    # the CSV: measured and predicted torque beside each other, the truth's too
    torque = np.array([float(r['torque_z [N m]']) for r in rows])
    predicted = np.array([float(r['friction_torque [N m]']) for r in rows])
    truth = np.array([float(r['truth_friction_torque [N m]']) for r in rows])
    assert np.sqrt(np.mean((predicted - truth) ** 2)) < np.sqrt(np.mean((torque - truth) ** 2))
    assert friction_rmse(rows) < 0.25 * friction_rmse(blind_rows)


def _estimates(out: Path) -> tuple[str, dict[str, dict[str, np.ndarray]]]:
    """The writer named in the output's MCAP header; per estimate topic, every field's column
    (with the log times and the header stamps)."""
    with open(out / f'{out.name}_0.mcap', 'rb') as handle:
        library = make_reader(handle).get_header().library
    topics: dict[str, dict[str, list]] = {}
    with BagReader(out) as reader:
        for topic in ESTIMATES:
            decode = reader.decoder(reader.topics[topic].typename)
            columns = topics.setdefault(topic, {})
            for m in reader.messages([topic]):
                msg = decode(m.data)
                stamp = msg.header.stamp
                row = {'log_ns': m.timestamp_ns,
                       'stamp_ns': stamp.sec * 1_000_000_000 + stamp.nanosec,
                       **{f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)
                          if f.name != 'header' and not f.name.startswith('__')}}
                for name, value in row.items():
                    columns.setdefault(name, []).append(value)
    return library, {t: {n: np.array(v) for n, v in c.items()} for t, c in topics.items()}


def _params(tmp_path: Path, **values: float) -> Path:
    path = tmp_path / f'spin_{len(list(tmp_path.iterdir()))}.yaml'
    path.write_text('/**/friction_estimator:\n  ros__parameters:\n' + ''.join(
        f'    {name}: {value!r}\n' for name, value in values.items()))
    return path


def test_a_spinning_bag_streams_with_the_whole_paths_estimates(tmp_path: Path) -> None:
    """needle_radius > 0: the streamed path (no CSV) decodes the rotation joint itself and
    writes what the whole path (the CSV forces it) writes, to rounding."""
    params = _params(tmp_path, needle_radius=RADIUS)
    got = {}
    for path, extra in (('streamed', []), ('whole', ['--csv', str(tmp_path / 'rows.csv')])):
        out = tmp_path / path
        assert process_bag.main([str(BAG), str(out), '--quiet', '--params-file', str(PHYSICAL),
                                 '--params-file', str(params), *extra]) == 0
        library, got[path] = _estimates(out)
        assert library.endswith(f'(process_bag, {path})'), library
    streamed, whole = got['streamed'], got['whole']
    worst = 0.0
    for topic in ESTIMATES:
        assert sorted(streamed[topic]) == sorted(whole[topic]), topic
        for name, want in whole[topic].items():
            have = streamed[topic][name]
            assert have.shape == want.shape and have.size > 1000, f'{topic} {name}'
            if want.dtype.kind == 'f':
                np.testing.assert_array_equal(np.isnan(have), np.isnan(want),
                                              err_msg=f'{topic} {name}')
                worst = max(worst, float(np.nanmax(np.abs(have - want), initial=0.0)))
            else:  # stamps, flags, phases, counts, names: equal
                np.testing.assert_array_equal(have, want, err_msg=f'{topic} {name}')
    print(f'spinning bag, streamed against whole: max |difference| {worst:.3g}')
    assert worst <= TOLERANCE
    # the spin reached the streamed friction (omega r from the rotation encoder)
    friction = streamed['/needle/friction']
    inside = friction['contact_length'] > 0.01
    assert np.median(friction['spin_velocity'][inside]) == pytest.approx(SPIN_RATE * RADIUS,
                                                                         rel=1e-3)
    assert np.all(friction['friction_torque'][inside] > 0.0)


def test_the_torque_as_evidence_takes_the_whole_path(tmp_path: Path) -> None:
    """torque_memory > 0: its scale fit runs over the whole recording, so the run is not
    streamed (without a CSV too)."""
    out = tmp_path / 'out'
    assert process_bag.main([str(BAG), str(out), '--quiet', '--params-file', str(PHYSICAL),
                             '--params-file', str(_params(tmp_path, needle_radius=RADIUS,
                                                          torque_memory=2.0))]) == 0
    assert _estimates(out)[0].endswith('(process_bag, whole)')
