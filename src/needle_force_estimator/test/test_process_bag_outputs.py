"""process_bag's outputs on every reference bag equal those recorded before its speed work.

`data/process_bag_outputs.json` holds, per run (bag, parameter file), a SHA-256 per output topic
of its messages' log times and CDR bytes in the reader's order, and of the CSV. The estimate
topics' bytes are every field of every estimate, so equal hashes mean bit-identical estimates;
the input topics' hashes check that they are copied byte for byte.

Record again (only for an intended change of the outputs):

    python src/needle_force_estimator/test/test_process_bag_outputs.py --record
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bagio import BagReader  # noqa: E402
from needle_force_estimator.tools import process_bag  # noqa: E402

ROOT = PKG_DIR.parents[1]
BAGS = ROOT / 'bags'
CONFIG = PKG_DIR / 'config'
FIXTURE = Path(__file__).resolve().parent / 'data' / 'process_bag_outputs.json'
NAMES = ['identification_case1', 'identification_case2', 'identification_case3',
         'identification_case4', 'insert_12mm_s', 'insert_1mm_s', 'insert_25mm_s',
         'prediction_dashed', 'prediction_solid', 'velocity_modulated']
# Every bag with the defaults; the identification bags with their identified friction (batch
# kernels, Model III); the insertions with the demo's porcine file ('detected' contact mode,
# the per-sample pipeline).
RUNS = [(name, None) for name in NAMES] + [
    (f'identification_case{k}', f'friction_case{k}.yaml') for k in (1, 2, 3, 4)] + [
    (name, 'porcine_tissue.yaml') for name in ('insert_12mm_s', 'insert_1mm_s', 'insert_25mm_s')]


def run_key(name: str, params: str | None) -> str:
    return f'{name}:{params or "defaults"}'


def _topic_hashes(out: Path) -> dict[str, str]:
    digests: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}
    with BagReader(out) as reader:
        for msg in reader.messages():
            digest = digests.setdefault(msg.topic, hashlib.sha256())
            digest.update(np.int64(msg.timestamp_ns).tobytes())
            digest.update(len(msg.data).to_bytes(4, 'little'))
            digest.update(msg.data)
            counts[msg.topic] = counts.get(msg.topic, 0) + 1
    return {topic: f'{counts[topic]}:{d.hexdigest()}' for topic, d in sorted(digests.items())}


def output_hashes(name: str, params: str | None, tmp: Path) -> dict[str, str]:
    """Run process_bag on one reference bag; hash every output topic and the CSV.

    Two runs: without ``--csv`` (the streaming path, chunk by chunk) and with it (the
    whole-bag path that joins truth and velocity to the CSV rows); both must write the same
    output bag.
    """
    params_args = ['--params-file', str(CONFIG / params)] if params else []
    out = tmp / f'{name}_out'
    assert process_bag.main([str(BAGS / name), str(out), '--quiet', '--overwrite',
                             *params_args]) == 0
    result = _topic_hashes(out)
    csv = tmp / f'{name}.csv'
    out_csv = tmp / f'{name}_out_csv'
    assert process_bag.main([str(BAGS / name), str(out_csv), '--quiet', '--csv', str(csv),
                             '--overwrite', *params_args]) == 0
    assert _topic_hashes(out_csv) == result, 'the CSV path wrote another output bag'
    result['csv'] = hashlib.sha256(csv.read_bytes()).hexdigest()
    return result


@pytest.fixture(scope='module')
def recorded() -> dict[str, dict[str, str]]:
    return json.loads(FIXTURE.read_text())


@pytest.mark.parametrize(('name', 'params'), RUNS, ids=[run_key(*r) for r in RUNS])
def test_outputs_unchanged(name, params, recorded, tmp_path):
    assert (BAGS / name).is_dir(), f'reference bag {name} missing'
    assert output_hashes(name, params, tmp_path) == recorded[run_key(name, params)]


def _record() -> None:
    import tempfile
    table = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, params in RUNS:
            table[run_key(name, params)] = output_hashes(name, params, Path(tmp))
            print(run_key(name, params), file=sys.stderr)
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(table, indent=1, sort_keys=True) + '\n')


if __name__ == '__main__':
    if sys.argv[1:] == ['--record']:
        _record()
    else:
        sys.exit(pytest.main([__file__, '-q']))
