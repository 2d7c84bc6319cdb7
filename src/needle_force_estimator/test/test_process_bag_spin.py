"""process_bag on a spinning insertion: the spin-aware friction end to end (bag in, bag out).

``insert_porcine_spin`` (2 rev/s, the 18 G needle) with the physical values and the needle's
radius: the output's FrictionEstimate carries the tangential slip and the predicted friction
torque, the CSV the measured and predicted torque, and the axial friction is far nearer the
truth than the spin-blind model's (the figures: benchmarks/accuracy.py --spin).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from needle_force_estimator.bag import BagReader
from needle_force_estimator.cli import process_bag

ROOT = Path(__file__).resolve().parents[3]
BAG = ROOT / 'bags' / 'insert_porcine_spin'
PHYSICAL = ROOT / 'bags' / 'physical_porcine_tissue.yaml'
RADIUS = 0.635e-3
SPIN_RATE = 4.0 * math.pi  # the bag's constant spin [rad/s]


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
