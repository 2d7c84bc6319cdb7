"""The ``process_bag`` workflow: a :class:`ProcessRequest` in, a :class:`ProcessResult` out.

:func:`run` processes one bag: it reads the parameters, checks the inputs before anything is
written, and decides once which velocity (:class:`Velocity`) and which path
(:class:`ProcessPath`) the run takes: the chunk-streamed path (:mod:`.process`) unless the CSV
is wanted, the ``detected`` contact mode runs on the causal velocity or the torque channel is
evidence (``torque_memory`` > 0), in which cases, and when the streamed path refuses the bag, the
whole-recording path (:mod:`.whole_process`).
:func:`run_batch` processes many bags in parallel on Dask (:mod:`.batch`). Neither prints its
result: the CLI (``cli.process_bag``) does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import io
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from needle_common.params import ConfigError

from ..bag import BagError, BagReader, add_custom_data, joint_state_parser
from ..compiled import jit
from ..core.pipeline import describe
from . import batch, evaluation
from . import process as streamed
from .stream import NotStreamableError
from .whole_bag import TISSUE_CHOICE_KEY, Configs, load_kernels, read_configs, velocity_method
from .whole_process import check_csv_path, gc_paused, process_whole

__all__ = ['VELOCITY_KEY', 'BatchResult', 'ProcessPath', 'ProcessRequest', 'ProcessResult',
           'Velocity', 'check_input', 'choose_path', 'process_one', 'run', 'run_batch',
           'starts_inside']

#: metadata.yaml custom_data key naming the velocity the estimates used (zero-lag or causal).
VELOCITY_KEY = 'needle_force_estimator.velocity'


class Velocity(enum.Enum):
    """The needle velocity an offline run uses."""

    #: Forward-backward (non-causal), what live cannot have.
    ZERO_LAG = 'zero_lag'
    #: The live observers' (causal), as the nodes compute it.
    CAUSAL = 'causal'

    @classmethod
    def of(cls, configs: Configs, *, causal: bool) -> Velocity:
        """``--causal``, else the observer's ``offline_velocity``."""
        if causal or configs.observer.offline_velocity != 'zero_lag':
            return cls.CAUSAL
        return cls.ZERO_LAG


class ProcessPath(enum.Enum):
    """How a bag is processed."""

    #: Chunk by chunk, never the whole recording in memory (single-file MCAP bags).
    STREAMED = 'streamed'
    #: The whole recording in memory: any bag, the CSV, the papers' detected set-up.
    WHOLE = 'whole'


@dataclass(frozen=True)
class ProcessRequest:
    """What to process: the ``process_bag`` options, typed.

    Attributes:
        input_bag: The bag (rosbag2 directory or ``.mcap`` file).
        output_bag: The output bag directory (must not exist unless ``overwrite``).
        params_file: ROS 2 parameter files, merged in order; None: the defaults.
        csv: Also write one row per wrench sample to this CSV file.
        joint_topic: ``sensor_msgs/JointState`` topic in the bag.
        wrench_topic: ``geometry_msgs/WrenchStamped`` topic in the bag.
        namespace: Namespace of the output estimate topics.
        overwrite: Replace an existing output bag and CSV file.
        quiet: No progress output.
        causal: The live observers' causal velocity instead of the params file's choice.
        workers: Batch: LocalCluster worker processes; None: one per bag, at most the cores.
        scheduler: Batch: address of an existing Dask scheduler.

    """

    input_bag: str
    output_bag: str
    params_file: Sequence[str] | None = None
    csv: str | None = None
    joint_topic: str = '/needle/joint_states'
    wrench_topic: str = '/needle/wrench'
    namespace: str = '/needle'
    overwrite: bool = False
    quiet: bool = False
    causal: bool = False
    workers: int | None = None
    scheduler: str | None = None


class ProcessResult(NamedTuple):
    """What a run did.

    Attributes:
        path: The path the run took.
        velocity: The velocity the estimates used.
        output: The output bag.
        summary: One line: samples in, messages out, speed, stage times, output.
        dropped: A line on the samples without an estimate, or '' when there are none.

    """

    path: ProcessPath
    velocity: Velocity
    output: Path
    summary: str
    dropped: str


class BatchResult(NamedTuple):
    """What a batch did.

    Attributes:
        bags: Per bag, in order: (done, its summary lines or the error line).
        summary: One line: bags, done, failed, output folder.
        failed: Bags that failed.

    """

    bags: list[tuple[bool, str]]
    summary: str
    failed: int


class _Progress:
    """Progress on stderr: a bar on a terminal, else one line per stage when it is done."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def show(self, stage: str, done: int, total: int) -> None:
        if self.quiet:
            return
        if not self.tty:  # a log, not a screen: the stage once, when it is done
            if done >= total:
                print(f'{stage:<10} done ({total})', file=sys.stderr, flush=True)
            return
        now = time.monotonic()
        if done < total and now - self._last < 0.2:
            return
        self._last = now
        fraction = done / total if total else 1.0
        bar = '#' * int(30 * fraction)
        end = '\r' if done < total else '\n'
        print(f'{stage:<10} [{bar:<30}] {100 * fraction:5.1f}% ({done}/{total})', end=end,
              file=sys.stderr, flush=True)

    def say(self, line: str) -> None:
        """A line on stderr (the start line), unless quiet."""
        if not self.quiet:
            print(line, file=sys.stderr, flush=True)


def check_input(request: ProcessRequest) -> None:
    """Refuse, before anything is written, a bag with no messages or without the inputs.

    Raises:
        BagError: Naming the bag, what is missing and what the bag has.

    """
    listed = streamed.listed_topics(Path(request.input_bag))
    if listed is None:
        with BagReader(request.input_bag) as reader:
            listed = reader.message_count, {t: i.typename for t, i in reader.topics.items()}
    count, topics = listed
    if count == 0:
        raise BagError(f'{request.input_bag}: the bag has no messages')
    missing = [t for t in (request.joint_topic, request.wrench_topic) if t not in topics]
    if missing:
        have = ', '.join(f'{t} ({kind})' for t, kind in sorted(topics.items()))
        raise BagError(f'{request.input_bag}: no topic {", ".join(missing)} (topics: '
                       f'{have or "none"})')


def starts_inside(request: ProcessRequest, configs: Configs) -> str:
    """The start-up warning when the tip is at or past the surface at the first joint sample.

    The F/T tare then cannot run before the contact ('' otherwise, or with ``tare_samples``
    0: no automatic tare wanted).
    """
    if configs.cutting.tare_samples == 0:
        return ''
    parse = joint_state_parser(configs.observer.joint)
    with BagReader(request.input_bag) as reader:
        for message in reader.messages([request.joint_topic]):
            parsed = parse(message.data)
            if parsed is None:
                continue
            position = parsed[1] / configs.observer.joint_scale
            entry = configs.cutting.entry_position
            if position - entry < 0.0:
                return ''
            return (f'the tip is at or past the tissue surface from the first sample '
                    f'(insertion position {position:.4g} m, entry_position={entry:g} m): the '
                    'F/T tare cannot run before the contact, the sensor\'s offset will be in '
                    'every force; give the surface where it is (entry_position, once)')
    return ''


def choose_path(request: ProcessRequest, configs: Configs, velocity: Velocity) -> ProcessPath:
    """The path a bag takes (the streamed one may still refuse a bag: then the whole one)."""
    if request.csv:  # the CSV joins truth and velocity to each row: the whole recording
        return ProcessPath.WHOLE
    if configs.friction.contact_mode == 'detected' and velocity is Velocity.CAUSAL:
        # the papers' set-up, kept on the per-sample pipeline its recorded outputs came from
        return ProcessPath.WHOLE
    if configs.friction.uses_torque:
        # the torque channel's scale fit (offline.torque_evidence) runs over the whole
        # recording's friction torque: not streamed (a spinning needle without it streams)
        return ProcessPath.WHOLE
    return ProcessPath.STREAMED


def run(request: ProcessRequest) -> ProcessResult:
    """Process one bag into ``request.output_bag`` (and the CSV).

    Raises:
        BagError: An unreadable bag, one without the inputs, an existing output.
        ConfigError: Bad parameter files.
        OSError: A CSV path that cannot be written.

    """
    begun = time.monotonic()
    progress = _Progress(request.quiet)
    read = read_configs(request.params_file)
    configs = read.configs
    output = Path(request.output_bag)
    if output.exists() and not request.overwrite:
        raise BagError(f'{output}: output exists (use --overwrite to replace it)')
    check_csv_path(request.csv, request.overwrite)
    check_input(request)
    files = (f'* = given in {", ".join(request.params_file)}' if request.params_file else
             'no parameter file: the defaults')
    progress.say(f'process_bag: {describe(configs._asdict(), read.given)} ({files})')
    for line in read.notes:
        progress.say(f'process_bag: {line}')
    for line in [*read.warnings, starts_inside(request, configs)]:
        if line:
            print(f'process_bag: warning: {line}', file=sys.stderr, flush=True)
    load_kernels()
    started = time.monotonic()
    startup = started - begun
    velocity = Velocity.of(configs, causal=request.causal)
    zero_lag = velocity is Velocity.ZERO_LAG
    custom_data = {VELOCITY_KEY: velocity_method(configs, zero_lag)}
    path = choose_path(request, configs, velocity)
    if path is ProcessPath.STREAMED:
        try:
            totals = streamed.process(
                Path(request.input_bag), output, configs, joint_topic=request.joint_topic,
                wrench_topic=request.wrench_topic, namespace=request.namespace,
                progress=lambda done, total: progress.show('chunks', done, total),
                custom_data=custom_data, zero_lag=zero_lag,
                search_progress=lambda done, total: progress.show('search', done, total))
        except NotStreamableError:
            path = ProcessPath.WHOLE
        else:
            seconds = totals.seconds
            summary, dropped = _summary(
                started, startup, totals.joint_samples, totals.wrench_samples, totals.counts,
                ((totals.last_stamp or 0) - (totals.first_stamp or 0)) * 1e-9,
                (seconds['read'], seconds['estimate'], seconds['write']), output,
                totals.dropped)
            return _result(path, velocity, output, summary, custom_data, dropped, request,
                           configs)
    with gc_paused():  # the whole recording: ~10^5 acyclic objects at a time
        whole = process_whole(
            request.input_bag, output, configs, joint_topic=request.joint_topic,
            wrench_topic=request.wrench_topic, namespace=request.namespace,
            csv_path=request.csv, zero_lag=zero_lag, custom_data=custom_data,
            progress=progress.show, started=started)
    summary, dropped = _summary(started, startup, whole.joint_samples, whole.wrench_samples,
                                whole.counts, whole.span, whole.stages, output, whole.dropped)
    return _result(path, velocity, output, summary, custom_data, dropped, request, configs)


def _result(path: ProcessPath, velocity: Velocity, output: Path, summary: str,
            custom_data: dict[str, str], dropped: str, request: ProcessRequest,
            configs: Configs) -> ProcessResult:
    """The result, with the output's check (tare, errors against the truth) in its summary.

    The check's lines go into the output's ``metadata.yaml`` too; a tare that never completed
    before the contact is also a warning on stderr.
    """
    check = evaluation.assess_output(output, configs.cutting, wrench_topic=request.wrench_topic,
                                     namespace=request.namespace)
    lines = [_with_choice(summary, custom_data)]
    extra: dict[str, str] = {}
    if check.tare:
        lines.append(f'process_bag: {check.tare}')
        extra[evaluation.TARE_KEY] = check.tare
        if check.tare_missed:
            print(f'process_bag: warning: {check.tare}', file=sys.stderr, flush=True)
    if check.errors is not None:
        truth = f'against {check.truth_topic} (RMSE): ' + evaluation.errors_line(check.errors)
        lines.append(f'process_bag: {truth}')
        extra[evaluation.TRUTH_KEY] = truth
    add_custom_data(output, extra)
    return ProcessResult(path, velocity, output, '\n'.join(lines), dropped)


def _with_choice(summary: str, custom_data: dict[str, str]) -> str:
    """The summary, and the tissue bank's line when it ran (no tissue state known)."""
    choice = custom_data.get(TISSUE_CHOICE_KEY)
    return f'{summary}\nprocess_bag: tissue bank: {choice}' if choice else summary


def _summary(started: float, startup: float, joints: int, wrenches: int,
             counts: dict[str, int], span: float, stages: tuple[float, float, float],
             output: Path, dropped: int) -> tuple[str, str]:
    elapsed = time.monotonic() - started
    total = startup + elapsed
    line = (f'process_bag: {joints} joint samples, {wrenches} wrench samples -> '
            + ', '.join(f'{n} {name}' for name, n in counts.items())
            + f' in {total:.2f} s ({span / total:.0f}x real time; start-up {startup:.2f} s '
            f'({jit.BACKEND} kernels), then {span / elapsed:.0f}x: read {stages[0]:.2f} s, '
            f'estimate {stages[1]:.2f} s, write {stages[2]:.2f} s) -> {output}')
    note = (f'process_bag: {dropped} samples dropped (non-finite, repeated stamps or no '
            'estimate); see the estimate topics for the rest') if dropped else ''
    return line, note


def process_one(bag: Path, out_dir: Path, request: ProcessRequest) -> str:
    """Process one bag of a batch into ``out_dir/<bag name>``; returns its summary line(s).

    Raises:
        batch.BagFailedError: The bag cannot be processed (the one-line reason).

    """
    name = batch.bag_name(bag)
    one = dataclasses.replace(request, input_bag=str(bag), output_bag=str(out_dir / name),
                              quiet=True,
                              csv=str(Path(request.csv) / f'{name}.csv') if request.csv
                              else None)
    err = io.StringIO()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            result = run(one)
    except (BagError, ConfigError, OSError) as exc:
        raise batch.BagFailedError(str(exc)) from None
    dropped = f'{result.dropped}\n' if result.dropped else ''
    return f'{result.summary}\n{err.getvalue()}{dropped}'.strip()


def run_batch(request: ProcessRequest, bags: list[Path]) -> BatchResult:
    """Process every bag into the folder ``request.output_bag`` (CSVs into ``request.csv``).

    Raises:
        batch.BatchError: Bad options or a Dask failure.

    """
    out_dir = Path(request.output_bag)
    if request.workers is not None and request.workers < 1:
        raise batch.BatchError('--workers must be at least 1')
    out_dir.mkdir(parents=True, exist_ok=True)
    if request.csv:
        Path(request.csv).mkdir(parents=True, exist_ok=True)
    outcomes = batch.run_bags(process_one, bags, out_dir, request, workers=request.workers,
                              scheduler=request.scheduler, quiet=request.quiet,
                              label='process_bag')
    failed = [o for o in outcomes if not o.ok]
    summary = (f'process_bag: {len(outcomes)} bags, {len(outcomes) - len(failed)} done, '
               f'{len(failed)} failed' + (f' ({", ".join(o.name for o in failed)})' if failed
                                          else '') + f' -> {out_dir}')
    return BatchResult([(True, str(o.value)) if o.ok else
                        (False, f'process_bag: error: {o.name}: {o.error}') for o in outcomes],
                       summary, len(failed))
