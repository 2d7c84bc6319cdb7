"""process_bag's outputs on every reference bag equal those recorded, within a stated tolerance.

`data/process_bag_outputs.json` holds, per run (bag, parameter file):

* per input topic, a SHA-256 of its messages' log times and CDR bytes in the reader's order
  (process_bag copies them byte for byte; that is portable);
* per estimate topic, its message count, a SHA-256 of its header stamps and log times (integers,
  portable) and, per field, numbers: for a float field its RMS, its largest magnitude, its count
  of non-finite values and every ``k``-th value (about :data:`POINTS` of them); for an integer,
  boolean or string field the count of each value;
* for the CSV runs the same numbers per column.

Floating-point results differ in the last bits between CPUs (the kernels' rounding, summation
order), so the floats are compared within :data:`RTOL`: a value agrees when
``|got - recorded| <= RTOL * (|recorded| + rms)``, ``rms`` the field's RMS over the run (so a
field that crosses zero is judged on its own scale). The integer fields (phase, puncture count,
flags) come from thresholds on those floats: each value's count may differ by at most
:data:`COUNT_SLACK` of the messages. A real change of the estimator moves the numbers by far
more than either.

Record again (only for an intended change of the outputs):

    python src/needle_force_estimator/test/test_process_bag_outputs.py --record
"""

from __future__ import annotations

import csv as csv_module
import dataclasses
import hashlib
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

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
# Every bag with the defaults (no tissue state known: the bank of tissue hypotheses, causal);
# the identification bags with the papers' case files (batch kernels, Model III); the
# insertions with the papers' porcine file ('detected' contact mode, the per-sample pipeline).
# All with --causal (the suite's estimator, zero-lag offline, is scored by
# benchmarks/accuracy.py and its own tests).
RUNS = [(name, None) for name in NAMES] + [
    (f'identification_case{k}', f'paper_case{k}.yaml') for k in (1, 2, 3, 4)] + [
    (name, 'paper_porcine_tissue.yaml')
    for name in ('insert_12mm_s', 'insert_1mm_s', 'insert_25mm_s')]

#: The topics process_bag adds; every other output topic is an input copied byte for byte.
ESTIMATE_TOPICS = ('/needle/velocity', '/needle/friction', '/needle/cutting_force',
                   '/needle/tissue_estimate')
#: Relative tolerance of a float against its recorded value (see the module docstring).
RTOL = 1e-6
#: The share of the messages by which an integer field's count of one value may differ.
COUNT_SLACK = 1e-3
#: About this many values per float field are kept.
POINTS = 200

# The runs whose CSV is compared too (each path, each contact-mode family once or more).
CSV_RUNS = {'velocity_modulated:defaults', 'identification_case2:paper_case2.yaml',
            'insert_25mm_s:paper_porcine_tissue.yaml'}


def run_key(name: str, params: str | None) -> str:
    return f'{name}:{params or "defaults"}'


def _flatten(msg: Any, prefix: str = '') -> dict[str, Any]:
    """A decoded message's fields by dotted name (nested messages flattened)."""
    out: dict[str, Any] = {}
    for field in dataclasses.fields(msg):
        value = getattr(msg, field.name)
        if dataclasses.is_dataclass(value):
            out.update(_flatten(value, f'{prefix}{field.name}.'))
        elif not field.name.startswith('__'):
            out[f'{prefix}{field.name}'] = value
    return out


def summarise(columns: dict[str, list[Any]]) -> dict[str, Any]:
    """Numbers that stand for the columns: see the module docstring."""
    out: dict[str, Any] = {}
    for name, values in sorted(columns.items()):
        if values and all(isinstance(v, float) for v in values):
            data = np.asarray(values, dtype=float)
            finite = data[np.isfinite(data)]
            step = max(1, math.ceil(data.size / POINTS))
            out[name] = {
                'rms': float(np.sqrt(np.mean(finite * finite))) if finite.size else 0.0,
                'max_abs': float(np.abs(finite).max()) if finite.size else 0.0,
                'nonfinite': int(data.size - finite.size),
                'step': step,
                'values': [None if not math.isfinite(v) else float(v) for v in data[::step]]}
        else:
            counts: dict[str, int] = {}
            for v in values:
                counts[str(v)] = counts.get(str(v), 0) + 1
            out[name] = {'counts': counts}
    return out


def _stamps_digest(stamps: list[int], times: list[int]) -> str:
    digest = hashlib.sha256()
    digest.update(np.asarray(stamps, dtype=np.int64).tobytes())
    digest.update(np.asarray(times, dtype=np.int64).tobytes())
    return digest.hexdigest()


def _csv_columns(path: Path) -> dict[str, list[Any]]:
    """The CSV's columns, numbers as floats (an integer column's as its text)."""
    with open(path, newline='') as handle:
        rows = list(csv_module.reader(handle))
    header, body = rows[0], rows[1:]
    columns: dict[str, list[Any]] = {}
    for i, name in enumerate(header):
        cells = [row[i] for row in body]
        try:
            if any(('.' in c or 'e' in c.lower() or 'nan' in c.lower()) for c in cells):
                columns[name] = [float(c) for c in cells]
                continue
        except ValueError:
            pass
        columns[name] = cells
    return columns


def run_outputs(name: str, params: str | None, tmp: Path, *, csv: bool = True
                ) -> dict[str, Any]:
    """Run process_bag on one reference bag; the numbers of every output topic (and CSV)."""
    out = tmp / f'{name}_out'
    table = tmp / f'{name}.csv'
    args = [str(BAGS / name), str(out), '--quiet', '--overwrite', '--causal']
    if csv:
        args += ['--csv', str(table)]
    if params:
        args += ['--params-file', str(CONFIG / params)]
    assert process_bag.main(args) == 0
    digests: dict[str, Any] = {}
    counts: dict[str, int] = {}
    fields: dict[str, dict[str, list[Any]]] = {}
    stamps: dict[str, tuple[list[int], list[int]]] = {}
    with BagReader(out) as reader:
        decoders = {t: reader.decoder(info.typename) for t, info in reader.topics.items()}
        for msg in reader.messages():
            counts[msg.topic] = counts.get(msg.topic, 0) + 1
            if msg.topic not in ESTIMATE_TOPICS:
                digest = digests.setdefault(msg.topic, hashlib.sha256())
                digest.update(np.int64(msg.timestamp_ns).tobytes())
                digest.update(len(msg.data).to_bytes(4, 'little'))
                digest.update(msg.data)
                continue
            flat = _flatten(decoders[msg.topic](msg.data))
            sec, nsec = flat.pop('header.stamp.sec'), flat.pop('header.stamp.nanosec')
            times = stamps.setdefault(msg.topic, ([], []))
            times[0].append(sec * 1_000_000_000 + nsec)
            times[1].append(msg.timestamp_ns)
            columns = fields.setdefault(msg.topic, {})
            for key, value in flat.items():
                columns.setdefault(key, []).append(value)
    result: dict[str, Any] = {}
    for topic in sorted(counts):
        if topic in ESTIMATE_TOPICS:
            result[topic] = {'count': counts[topic],
                             'stamps': _stamps_digest(*stamps[topic]),
                             'fields': summarise(fields[topic])}
        else:
            result[topic] = f'{counts[topic]}:{digests[topic].hexdigest()}'
    if csv:
        columns = _csv_columns(table)
        result['csv'] = {'count': len(next(iter(columns.values()), [])),
                         'fields': summarise(columns)}
    return result


def assert_outputs_agree(got: dict[str, Any], expected: dict[str, Any]) -> None:
    """Inputs byte for byte; estimates within RTOL and COUNT_SLACK (module docstring)."""
    assert sorted(got) == sorted(expected), 'the output topics differ'
    for topic, want in expected.items():
        have = got[topic]
        if isinstance(want, str):
            assert have == want, f'{topic}: the input topic was not copied byte for byte'
            continue
        assert have['count'] == want['count'], f'{topic}: message count'
        if 'stamps' in want:
            assert have['stamps'] == want['stamps'], f'{topic}: stamps or log times'
        assert sorted(have['fields']) == sorted(want['fields']), f'{topic}: the fields differ'
        for name, w in want['fields'].items():
            h = have['fields'][name]
            where = f'{topic} {name}'
            if 'counts' in w:
                slack = COUNT_SLACK * want['count']
                for value in set(w['counts']) | set(h['counts']):
                    assert abs(h['counts'].get(value, 0) - w['counts'].get(value, 0)) <= slack, \
                        f'{where}: count of {value!r} {h["counts"].get(value, 0)} against ' \
                        f'{w["counts"].get(value, 0)} (slack {slack:.1f})'
                continue
            scale = w['rms']
            for key in ('rms', 'max_abs'):
                assert abs(h[key] - w[key]) <= RTOL * (abs(w[key]) + scale), \
                    f'{where}: {key} {h[key]!r} against {w[key]!r} (rtol {RTOL})'
            assert h['nonfinite'] == w['nonfinite'], f'{where}: non-finite values'
            assert h['step'] == w['step'] and len(h['values']) == len(w['values'])
            have_v = np.array([np.nan if v is None else v for v in h['values']])
            want_v = np.array([np.nan if v is None else v for v in w['values']])
            np.testing.assert_array_equal(np.isnan(have_v), np.isnan(want_v), err_msg=where)
            ok = np.isnan(want_v) | (np.abs(have_v - want_v)
                                     <= RTOL * (np.abs(want_v) + scale))
            if not ok.all():
                i = int(np.argmin(ok))
                raise AssertionError(
                    f'{where}: value {i * w["step"]} is {have_v[i]!r} against {want_v[i]!r} '
                    f'(rtol {RTOL}, field RMS {scale:.3g}); {np.count_nonzero(~ok)} of '
                    f'{ok.size} kept values differ')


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
    got = run_outputs(name, params, tmp_path, csv=False)
    assert library(name, tmp_path).endswith('(process_bag, streamed)' if streamed
                                            else '(process_bag, whole)')
    assert_outputs_agree(got, {k: v for k, v in expected.items() if k != 'csv'})
    if run_key(name, params) in CSV_RUNS:
        assert_outputs_agree(run_outputs(name, params, tmp_path), expected)


def _record() -> None:
    import tempfile
    table = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, params in RUNS:
            key = run_key(name, params)
            table[key] = run_outputs(name, params, Path(tmp), csv=key in CSV_RUNS)
            print(run_key(name, params), file=sys.stderr)
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(table, sort_keys=True, separators=(',', ':')) + '\n')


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
    CSV forces it) take a rigid tissue for the slab that does not move (the rigid tissue's
    model, or a tissue state so stiff that the friction moves it less than an encoder count),
    say so in the summary and in metadata.yaml, and write the same estimates."""
    import yaml

    estimates = {}
    for path, extra in (('streamed', []), ('whole', ['--csv', str(tmp_path / 'rows.csv')])):
        out = tmp_path / path
        assert process_bag.main([str(BAGS / 'identification_rigid'), str(out),
                                 '--params-file', str(BAGS / 'physical_case1.yaml'),
                                 *extra]) == 0
        summary = capsys.readouterr().out
        assert 'tissue bank: whole recording: ' in summary, summary
        info = yaml.safe_load((out / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        line = info['custom_data']['needle_force_estimator.tissue_choice']
        assert line in summary
        taken = line.split(', the most likely')[0]
        rigid = "the rigid tissue's model" in taken
        stiffness = re.search(r'tissue_stiffness: ([0-9.e+]+)', taken)
        # (0.3 N of friction moves a 10 kN/m tissue 30 um: a few encoder counts)
        assert rigid or (stiffness is not None and float(stiffness.group(1)) >= 1e4), line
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


def test_the_comparison_takes_rounding_and_refuses_a_change():
    """The tolerance check passes a last-bits difference and fails a real one."""
    rng = np.random.default_rng(3)
    force = list(rng.normal(0.0, 0.5, 1000))
    phase = [int(p) for p in rng.integers(0, 5, 1000)]
    recorded = {'/needle/friction': {'count': 1000, 'stamps': 'x',
                                     'fields': summarise({'force': force, 'phase': phase})},
                '/needle/wrench': '1000:abc'}

    def with_force(values, phases=phase, wrench='1000:abc'):
        return {'/needle/friction': {'count': 1000, 'stamps': 'x',
                                     'fields': summarise({'force': values, 'phase': phases})},
                '/needle/wrench': wrench}
    rounded = [float(np.nextafter(v, np.inf)) * (1 + 1e-12) for v in force]
    assert_outputs_agree(with_force(rounded), recorded)
    one_flip = list(phase)
    one_flip[7] = (one_flip[7] + 1) % 5
    assert_outputs_agree(with_force(force, one_flip), recorded)
    for changed in ([v + 1e-3 for v in force], [v * 1.0001 for v in force]):
        with pytest.raises(AssertionError):
            assert_outputs_agree(with_force(changed), recorded)
    with pytest.raises(AssertionError, match='byte for byte'):
        assert_outputs_agree(with_force(force, wrench='1000:abd'), recorded)
    with pytest.raises(AssertionError, match='count of'):
        assert_outputs_agree(with_force(force, [0] * 1000), recorded)
