"""process_bag's outputs on every reference bag equal those recorded before its speed work.

`data/process_bag_outputs.json` holds, per run (bag, parameter file), a SHA-256 per output topic
of its messages' log times and CDR bytes in the reader's order, and of the CSV (recorded before
the streaming path existed, by the whole-recording path). The estimate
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
from mcap.reader import make_reader

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import BagReader  # noqa: E402
from needle_force_estimator.cli import process_bag  # noqa: E402

ROOT = PKG_DIR.parents[1]
BAGS = ROOT / 'bags'
CONFIG = PKG_DIR / 'config'
FIXTURE = Path(__file__).resolve().parent / 'data' / 'process_bag_outputs.json'
NAMES = ['identification_case1', 'identification_case2', 'identification_case3',
         'identification_case4', 'insert_12mm_s', 'insert_1mm_s', 'insert_25mm_s',
         'prediction_dashed', 'prediction_solid', 'velocity_modulated']
# Every bag with the defaults (no tissue state known: the tissue choice, causal, among the
# papers' estimator, the rigid tissue's and the live tissue states); the identification bags
# with the papers' case files (batch kernels, Model III); the insertions with the papers'
# porcine file ('detected' contact mode, the per-sample pipeline). All with --causal (the
# suite's estimator, zero-lag offline, is scored by benchmarks/accuracy.py and its own tests).
RUNS = [(name, None) for name in NAMES] + [
    (f'identification_case{k}', f'paper_case{k}.yaml') for k in (1, 2, 3, 4)] + [
    (name, 'paper_porcine_tissue.yaml')
    for name in ('insert_12mm_s', 'insert_1mm_s', 'insert_25mm_s')]


# The runs whose CSV is compared too (each path, each contact-mode family once or more).
CSV_RUNS = {'velocity_modulated:defaults', 'identification_case2:paper_case2.yaml',
            'insert_25mm_s:paper_porcine_tissue.yaml'}


def run_key(name: str, params: str | None) -> str:
    return f'{name}:{params or "defaults"}'


def output_hashes(name: str, params: str | None, tmp: Path, *, csv: bool = True
                  ) -> dict[str, str]:
    """Run process_bag on one reference bag; hash every output topic (and the CSV)."""
    out = tmp / f'{name}_out'
    table = tmp / f'{name}.csv'
    args = [str(BAGS / name), str(out), '--quiet', '--overwrite', '--causal']
    if csv:
        args += ['--csv', str(table)]
    if params:
        args += ['--params-file', str(CONFIG / params)]
    assert process_bag.main(args) == 0
    digests: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}
    with BagReader(out) as reader:
        for msg in reader.messages():
            digest = digests.setdefault(msg.topic, hashlib.sha256())
            digest.update(np.int64(msg.timestamp_ns).tobytes())
            digest.update(len(msg.data).to_bytes(4, 'little'))
            digest.update(msg.data)
            counts[msg.topic] = counts.get(msg.topic, 0) + 1
    result = {topic: f'{counts[topic]}:{d.hexdigest()}' for topic, d in sorted(digests.items())}
    if csv:
        result['csv'] = hashlib.sha256(table.read_bytes()).hexdigest()
    return result


def library(name: str, tmp: Path) -> str:
    """The writer named in the output file's MCAP header."""
    with open(tmp / f'{name}_out' / f'{name}_out_0.mcap', 'rb') as handle:
        return make_reader(handle).get_header().library


@pytest.fixture(scope='module')
def recorded() -> dict[str, dict[str, str]]:
    return json.loads(FIXTURE.read_text())


@pytest.mark.parametrize(('name', 'params'), RUNS, ids=[run_key(*r) for r in RUNS])
def test_outputs_unchanged(name, params, recorded, tmp_path):
    """Without --csv the batch-kernel runs stream; the CSV runs take the whole recording."""
    assert (BAGS / name).is_dir(), f'reference bag {name} missing'
    expected = recorded[run_key(name, params)]
    # 'detected' contact mode: the per-sample pipeline, not streamed
    streamed = params != 'paper_porcine_tissue.yaml'
    got = output_hashes(name, params, tmp_path, csv=False)
    assert library(name, tmp_path).endswith('(process_bag, streamed)' if streamed
                                            else '(process_bag, whole)')
    assert got == {k: v for k, v in expected.items() if k != 'csv'}
    if run_key(name, params) in CSV_RUNS:
        assert output_hashes(name, params, tmp_path) == expected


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


@pytest.mark.parametrize(('extra', 'method'), [([], 'zero_lag'), (['--causal'], 'causal')])
def test_output_metadata_names_the_velocity(extra, method, tmp_path):
    """process_bag's default is the zero-lag velocity; its metadata.yaml says which was used."""
    import yaml

    out = tmp_path / 'out'
    assert process_bag.main([str(BAGS / 'velocity_modulated'), str(out), '--quiet',
                             *extra]) == 0
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data']['needle_force_estimator.velocity'].startswith(method)


def test_the_tissue_choice_is_recorded_and_the_same_on_both_paths(tmp_path, capsys):
    """Physical values only, zero-lag: the streamed path (two passes) and the whole one (the
    CSV forces it) take the rigid tissue's model for the slab that does not move, say so in
    the summary and in metadata.yaml, and write the same estimates."""
    import yaml

    estimates = {}
    for path, extra in (('streamed', []), ('whole', ['--csv', str(tmp_path / 'rows.csv')])):
        out = tmp_path / path
        assert process_bag.main([str(BAGS / 'identification_rigid'), str(out),
                                 '--params-file', str(BAGS / 'physical_case1.yaml'),
                                 *extra]) == 0
        summary = capsys.readouterr().out
        assert "tissue choice: whole recording: the rigid tissue's model" in summary, summary
        info = yaml.safe_load((out / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        line = info['custom_data']['needle_force_estimator.tissue_choice']
        assert line.startswith("whole recording: the rigid tissue's model"), line
        with open(out / f'{path}_0.mcap', 'rb') as handle:
            assert make_reader(handle).get_header().library.endswith(f'(process_bag, {path})')
        with BagReader(out) as reader:
            decode = reader.decoder('needle_msgs/msg/CuttingForce')
            estimates[path] = np.array([
                (m.timestamp_ns, msg.friction_force, msg.cutting_force)
                for m in reader.messages(['/needle/cutting_force'])
                for msg in (decode(m.data),)])
    # the zero-lag velocity streams equal to the whole recording's to rounding
    streamed, whole = estimates['streamed'], estimates['whole']
    assert streamed.shape == whole.shape and streamed.shape[0] == 8300
    np.testing.assert_array_equal(streamed[:, 0], whole[:, 0])
    np.testing.assert_allclose(streamed[:, 1:], whole[:, 1:], rtol=0.0, atol=1e-9)
