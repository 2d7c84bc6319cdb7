"""The ``identify`` workflow: fit the models to bags (:func:`run`) or score them (:func:`predict`).

Both take an :class:`IdentifyRequest` and return an :class:`IdentifyResult`; the CLI
(``cli.identify``) only parses and prints.

What BASE and the bags must hold, what FITTED and the report get: ``identify --help`` and the
README. The fits are :mod:`.fit`'s over :mod:`.recording`'s recordings, the report
:mod:`.report`'s; many bags read and fits run in parallel on Dask (``offline.batch``).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from needle_common.param_files import load_parameter_file
from needle_common.params import ConfigError, check_unknown
from needle_common.progress import progress_bar

from .. import identify as ident
from ..bag import BagError, BagReader, read_joint_states, read_wrench
from ..core.friction_config import ROTATION_JOINT, FrictionConfig
from ..offline import batch
from ..offline.whole_bag import Configs, load_configs
from . import report as rep
from .report_text import fitted_header, identify_report, torque_report

__all__ = ['TISSUE_STRUCTURES', 'IdentifyRequest', 'IdentifyResult', 'predict', 'run']


@dataclass(frozen=True)
class IdentifyRequest:
    """What to identify (or, with ``predict``, to score): the ``identify`` options, typed.

    Attributes:
        bags: rosbag2 directories (MCAP or sqlite3), or folders of them.
        params_file: BASE.yaml (identify) or FITTED.yaml (predict).
        report: Report directory.
        output: FITTED.yaml to write (identify only).
        predict: Score FITTED on the bags instead of fitting.
        model: Models to fit or score, the first the friction_estimator's; None: all.
        starts: Starts per pooled fit (>= 1).
        slow_gain: a1s [1/s] instead of choosing it; None: chosen on a grid.
        no_cycles: Skip the per-cycle fits.
        no_stribeck: Fit no Stribeck hump (mu_s = mu_c, alpha = 0).
        tip_free: Fit every bag on the samples whose tip is behind its deepest point.
        tissue: The tissue state's structure: 'choose' or one of :data:`TISSUE_STRUCTURES`.
        no_torque: Fit a spinning needle's force alone (its ``torque.z`` not an output).
        joint_topic: ``sensor_msgs/JointState`` topic in the bags.
        wrench_topic: ``geometry_msgs/WrenchStamped`` topic in the bags.
        workers: Dask LocalCluster worker processes; None: serial unless a folder is named.
        scheduler: Dask scheduler address instead of a LocalCluster.
        quiet: No progress bars.

    """

    bags: Sequence[str]
    params_file: str
    report: str
    output: str | None = None
    predict: bool = False
    model: Sequence[str] | None = None
    starts: int = 3
    slow_gain: float | None = None
    no_cycles: bool = False
    no_stribeck: bool = False
    tip_free: bool = False
    tissue: str = 'choose'
    no_torque: bool = False
    joint_topic: str = '/needle/joint_states'
    wrench_topic: str = '/needle/wrench'
    workers: int | None = None
    scheduler: str | None = None
    quiet: bool = False


class IdentifyResult(NamedTuple):
    """What a run wrote, and its one-line summary.

    Attributes:
        output: The FITTED.yaml written (None for predict).
        report: The report's ``report.md``.
        summary: One line: bags, samples, models and their RMSE, time, files.

    """

    output: Path | None
    report: Path
    summary: str


TRUTH_TOPIC = '/needle/sim/truth'
#: a1s candidates: 1 to 400 1/s, factor ~1.5 (001 tuned 9 for gelatin, 22 for agar).
SLOW_GAIN_GRID = tuple(float(f'{v:.3g}') for v in np.geomspace(1.0, 400.0, 16))


@dataclass
class _Bag:
    name: str
    joint_stamps: np.ndarray
    joint_positions: np.ndarray
    wrench_stamps: np.ndarray
    force_z: np.ndarray
    truth_excluded: np.ndarray | None  # per wrench sample (None: no truth topic)
    torque_z: np.ndarray | None = None  # per wrench sample
    rotation: tuple[np.ndarray, np.ndarray] | None = None  # needle_rotation: stamps, angles


def _read_bag(path: str, joint: str, joint_topic: str, wrench_topic: str,
              spin: bool = False) -> _Bag:
    """One bag's samples; with ``spin`` (a needle radius given) also the rotation joint's."""
    if not Path(path).exists():
        raise BagError(f'{path}: no such bag')
    with BagReader(path, on_warning=lambda text: None) as reader:
        for topic, what in ((wrench_topic, 'wrench'), (joint_topic, 'joint states')):
            if topic not in reader.topics or reader.topics[topic].count == 0:
                raise BagError(f'{path}: no {what} ({topic}; topics: '
                               f'{", ".join(sorted(reader.topics)) or "none"})')
        t_joint, q_joint = read_joint_states(reader, joint_topic, joint)
        t_wrench, force, torque = read_wrench(reader, wrench_topic)
        rotation = None
        with contextlib.suppress(BagError):  # no rotation joint: no spin
            rotation = read_joint_states(reader, joint_topic, ROTATION_JOINT) if spin else None
        excluded = None
        if TRUTH_TOPIC in reader.topics and reader.topics[TRUTH_TOPIC].count:
            rows = []
            for msg in reader.messages([TRUTH_TOPIC]):
                truth = reader.decode(msg)
                stamp = truth.header.stamp.sec + 1e-9 * truth.header.stamp.nanosec
                rows.append((stamp, truth.cutting_force + truth.puncture_force))
            table = np.array(rows, dtype=np.float64).reshape(-1, 2)
            tip_force = np.interp(t_wrench, table[:, 0], table[:, 1], left=0.0, right=0.0)
            excluded = tip_force > 0.0
    if t_joint.size == 0:
        raise BagError(f'{path}: {joint_topic} has no joint {joint!r}')
    return _Bag(Path(path).name, t_joint, q_joint, t_wrench, force[:, 2], excluded,
                torque[:, 2], rotation)


def _check_keys(params_file: str | Path) -> None:
    """Refuse a key no node declares (a misspelt parameter must not be silently ignored).

    The nodes' own sections only: a ``/**`` section reaches every stage, each taking the names
    it declares, and `load_configs` checks it as the nodes and process_bag do.
    """
    from ..core.cutting_config import CuttingConfig
    from ..core.observer_config import ObserverConfig

    known = {'velocity_observer': ObserverConfig.parameter_names(),
             'friction_estimator': FrictionConfig.parameter_names(),
             'cutting_estimator': CuttingConfig.parameter_names()}
    for node, names in known.items():
        try:
            values = load_parameter_file(params_file, node, wildcard=False)
        except ConfigError as exc:
            if 'no entry' in str(exc):
                continue
            raise
        check_unknown(values, names, context=f'{node} in {params_file}')


def _mass(params_file: str, configs: Configs) -> float:
    """The needle mass from the file (cutting_estimator: mass or needle_pipeline: cutting.mass)."""
    for node, key in (('cutting_estimator', 'mass'), ('needle_pipeline', 'cutting.mass')):
        try:
            if key in load_parameter_file(params_file, node):
                return configs.cutting.mass
        except ConfigError as exc:
            if 'no entry' not in str(exc):
                raise
    raise ConfigError(f'{params_file}: no needle mass (cutting_estimator: mass [kg]); '
                      'F_int = force.z - m*a needs it')


def _load(params_file: str) -> tuple[Path, Configs, float]:
    """The parameter file (checked: exists, known keys), its configs and the needle mass."""
    path = Path(params_file)
    if not path.is_file():
        raise ConfigError(f'{path}: no such parameter file')
    _check_keys(path)
    configs = load_configs(path)
    if configs.friction.fallback:  # no tissue state known: the suite's model fits one
        configs = Configs(configs.observer, FrictionConfig.from_parameters(
            {**configs.friction.to_parameters(), 'bristle_drive': 'displacement',
             'velocity_source': 'auto'}), configs.cutting)
    return path, configs, _mass(params_file, configs)


def _recordings(bags: Sequence[_Bag], configs: Configs, mass: float,
                torque: bool = True) -> list[ident.Recording]:
    return [ident.make_recording(b.name, b.joint_stamps, b.joint_positions, b.wrench_stamps,
                                 b.force_z, observer_config=configs.observer,
                                 friction_config=configs.friction, mass=mass,
                                 rotation=b.rotation, torque_z=b.torque_z if torque else None)
            for b in bags]


def _progress(total: int, label: str, quiet: bool) -> Any:
    """A bar on a terminal, one line per stage otherwise (needle_common.progress)."""
    return progress_bar(total, label, quiet=quiet, leave=False)


def run(request: IdentifyRequest) -> IdentifyResult:
    """Fit the models to the bags; write FITTED.yaml and the report.

    Raises:
        ConfigError: Bad options or parameter files.
        IdentificationError: Bags that cannot be identified.

    """
    started = time.monotonic()
    if not request.output:
        raise ConfigError('--output FITTED.yaml is required (or use --predict)')
    if request.starts < 1:
        raise ConfigError(f'--starts={request.starts}: must be >= 1')
    models = list(dict.fromkeys(request.model or ident.FIT_MODELS))
    base_path, configs, mass = _load(request.params_file)
    base_doc = yaml.safe_load(base_path.read_text(encoding='utf-8'))
    parallel = (request.workers is not None or request.scheduler is not None
                or any(Path(p).is_dir() and not batch.is_bag(Path(p)) for p in request.bags))
    if request.workers is not None and request.workers < 1:
        raise ConfigError(f'--workers={request.workers}: must be >= 1')
    paths = [str(p) for p in batch.find_bags(request.bags)] if parallel else list(request.bags)
    client_context: Any = (batch.dask_client(request.workers, request.scheduler, len(paths))
                           if parallel else contextlib.nullcontext())
    with client_context as client:
        return _fit_and_write(request, started, client, paths, models, base_doc, configs, mass)


def _map(client: Any, function: Any, items: Sequence[Any], names: Sequence[str], *extra: Any,
         quiet: bool, label: str) -> list[batch.Outcome]:
    """``function(item, *extra)`` for each item: on the Dask client, or here one after another.

    Either way an item that fails with :class:`~.batch.BagFailedError` (a bag that cannot be
    used) comes back as a failed outcome; any other exception propagates here.
    """
    if client is not None:
        return batch.run_tasks(client, function, items, names, *extra, quiet=quiet, label=label)
    with _progress(len(items), label, quiet) as bar:
        outcomes = []
        for item, name in zip(items, names, strict=True):
            try:
                outcomes.append(batch.Outcome(name, True, function(item, *extra), ''))
            except batch.BagFailedError as exc:
                outcomes.append(batch.Outcome(name, False, None, str(exc)))
            bar.update()
    return outcomes


def _prepare(path: str, configs: Configs, mass: float, topics: tuple[str, str],
             tip_free: bool, torque: bool = True) -> ident.Recording:
    """One bag -> its checked identification recording (module level: a Dask task).

    Raises:
        batch.BagFailedError: The bag cannot be read or is no identification run.

    """
    try:
        bag = _read_bag(path, configs.observer.joint, *topics,
                        spin=configs.friction.needle_radius > 0.0)
        rec = _recordings([bag], configs, mass, torque)[0]
        try:
            ident.check_identification(rec, configs.friction, tip_free=tip_free)
        except ident.IdentificationError as first:
            if tip_free:
                raise
            # the tip cuts fresh tissue (or the shaft leaves it) somewhere: scored where the
            # tip is behind its deepest point, if the recording has enough of those samples
            try:
                ident.check_identification(rec, configs.friction, tip_free=True)
            except ident.IdentificationError:
                raise first from None
            rec = replace(rec, tip_free=True)
        else:
            rec = replace(rec, tip_free=tip_free)
    except (BagError, ConfigError, ident.IdentificationError) as exc:
        raise batch.BagFailedError(str(exc)) from None
    return rec


#: The tissue structures identify compares (``--tissue``): the BASE's friction section with
TISSUE_STRUCTURES = {
    'rigid': {'tissue': 'rigid', 'tissue_damping': 0.0, 'tissue_stiffness': 0.0},  # none
    'contact': {'tissue_engagement': 'contact'},  # the tissue along the shaft dragged
    'whole': {'tissue_engagement': 'whole'},      # the whole body dragged
}


def _structures(request: IdentifyRequest, base: FrictionConfig,
                dynamic: Sequence[str]) -> dict[str, FrictionConfig]:
    """The base of each tissue structure to fit: all of them, or the one ``--tissue`` names.

    Only the suite's model has a tissue state (displacement-driven bristles, a dynamic model);
    a BASE that gives one (tissue: kelvin_voigt) or declares the tissue rigid is kept.
    """
    if (not dynamic or not ident.fits_tissue(dynamic[0], base)
            or (request.tissue == 'choose' and base.tissue_known)):
        return {'base': base}
    names = list(TISSUE_STRUCTURES) if request.tissue == 'choose' else [request.tissue]
    return {n: replace(base, **TISSUE_STRUCTURES[n]) for n in names}  # type: ignore[arg-type]


def _fit(task: tuple[Sequence[ident.Segment], str, dict[str, Any]], base: FrictionConfig,
         stribeck: bool) -> ident.Fit:
    """One fit: (segments, model, fit_model's options) (module level: a Dask task)."""
    segments, model, options = task
    return ident.fit_model(segments, model, base, stribeck=stribeck, **options)


def _fits(client: Any, tasks: Sequence[tuple[Sequence[ident.Segment], str, dict[str, Any]]],
          names: list[str], request: IdentifyRequest, base: FrictionConfig,
          label: str) -> list[ident.Fit]:
    outcomes = _map(client, _fit, tasks, names, base, not request.no_stribeck, quiet=request.quiet,
                    label=label)
    if failed := [o for o in outcomes if not o.ok]:
        raise ident.IdentificationError('; '.join(f'{o.name}: {o.error}' for o in failed))
    return [o.value for o in outcomes]


def _fit_and_write(request: IdentifyRequest, started: float, client: Any, paths: list[str],
                   models: list[str], base_doc: Any, configs: Configs,
                   mass: float) -> IdentifyResult:
    outcomes = _map(client, _prepare, paths, [batch.bag_name(Path(p)) for p in paths], configs,
                    mass, (request.joint_topic, request.wrench_topic), request.tip_free,
                    not request.no_torque, quiet=request.quiet, label='bags')
    skipped = [o for o in outcomes if not o.ok]
    recordings = [o.value for o in outcomes if o.ok]
    for outcome in skipped if recordings else ():  # one rule, here and on Dask: left out
        error = outcome.error.removeprefix(f'{outcome.name}: ')
        print(f'identify: {outcome.name}: {error} (left out)', file=sys.stderr)
    if not recordings:
        raise ConfigError('no bag could be used: ' + '; '.join(
            f'{o.name}: {o.error.removeprefix(f"{o.name}: ")}' for o in skipped))

    # -- slow observer (001)
    slow_gains = None
    gain_table: list[tuple[float, float]] = []
    a1s = request.slow_gain
    if a1s is not None and not a1s > 0.0:
        raise ConfigError(f'--slow-gain={a1s}: must be > 0')
    if configs.friction.source == 'slow':
        if a1s is None:
            with _progress(len(SLOW_GAIN_GRID), 'a1s', request.quiet) as bar:
                a1s, gain_table = ident.choose_slow_gain(
                    recordings, configs.friction, grid=SLOW_GAIN_GRID, progress=bar.update)
        recordings = [ident.with_slow_gain(rec, a1s) for rec in recordings]
        slow_gains = [a1s, a1s * a1s / 4.0]

    # -- fits: pooled over all bags, then per cycle
    for rec in recordings:
        if rec.tip_free and not request.tip_free:
            print(f'identify: {rec.name}: the tip cuts fresh tissue or the shaft leaves it: '
                  'scored where the tip is behind its deepest point (as --tip-free)',
                  file=sys.stderr)
    scored = [ident.tip_free_mask(rec, configs.friction) if rec.tip_free
              else np.ones(rec.size, dtype=bool) for rec in recordings]
    everything = list(zip(recordings, scored, strict=True))
    cycles = [(rec, mask & free) for rec, free in everything for mask in ident.cycle_masks(rec)
              if np.any(mask & free)]
    dynamic = [m for m in models if m != 'karnopp']
    pooled: dict[str, ident.Fit] = {}
    cycle_fits: dict[str, list[ident.Fit]] = {m: [] for m in models}
    pooled_start = ident.data_start(everything, 'III-B', configs.friction)
    if 'karnopp' in models:  # linear least squares: here, at once
        pooled['karnopp'] = ident.fit_karnopp_model(everything)
        if not request.no_cycles:
            cycle_fits['karnopp'] = [ident.fit_karnopp_model([c]) for c in cycles]
    # the models' pooled fits are independent of each other, then each cycle's fit starts from
    # its model's pooled optimum (the spread of the cycles about it: a cycle alone may prefer
    # another, unphysical trade-off of the LuGre parameters)
    # the tissue's structure (rigid, dragged along the contact, dragged as a whole): each
    # fitted with the first dynamic model, the lowest RMSE chosen (BASE may fix it)
    structures = _structures(request, configs.friction, dynamic)
    tried: dict[str, ident.Fit] = {}
    if len(structures) > 1:
        for name, base in structures.items():
            tried[name], = _fits(client, [(everything, dynamic[0], {
                'n_starts': request.starts, 'start': pooled_start})], [f'{dynamic[0]} {name}'],
                request, base, f'tissue {name}')
        chosen = min(tried, key=lambda n: tried[n].rmse)
        configs = Configs(configs.observer, structures[chosen], configs.cutting)
    fits = _fits(client, [(everything, m, {'n_starts': request.starts, 'start': pooled_start})
                          for m in dynamic[1 if tried else 0:]],
                 [f'{m} pooled' for m in dynamic[1 if tried else 0:]], request,
                 configs.friction, 'pooled fits')
    if tried:
        fits = [tried[chosen], *fits]
    pooled.update(zip(dynamic, fits, strict=True))
    if not request.no_cycles and cycles:
        tasks = [([cycle], m, {'starts': [pooled[m].values]}) for m in dynamic for cycle in cycles]
        names = [f'{m} cycle {k + 1}' for m in dynamic for k in range(len(cycles))]
        fits = _fits(client, tasks, names, request, configs.friction, 'cycle fits')
        for (_, model, _), fit in zip(tasks, fits, strict=True):
            cycle_fits[model].append(fit)

    # every section carries the Karnopp fit too: those keys are friction_estimator's
    karnopp = pooled['karnopp'].values if 'karnopp' in pooled else {}
    model_params = {m: ident.model_config(configs.friction, m,
                                          {**karnopp, **pooled[m].values}).to_parameters()
                    for m in models}
    simulated = {rec.name: {m: _model_force(rec, FrictionConfig.from_parameters(model_params[m]))
                            for m in models} for rec in recordings}
    rmse = {m: {rec.name: ident.rmse_row(rec.velocity_fast, np.where(
        mask, simulated[rec.name][m] - rec.measured_friction, np.nan))
                for rec, mask in everything} for m in models}

    # -- write (nothing above writes)
    document = rep.fitted_document(base_doc, model_params, models[0], slow_gains)
    assert request.output is not None  # run() refuses a request without one
    output = Path(request.output)
    report = Path(request.report)
    report.mkdir(parents=True, exist_ok=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    rep.write_document(document, output, fitted_header(
        request.params_file, [r.name for r in recordings], models[0], slow_gains))
    lines = identify_report(request.params_file, request.output, request.starts, recordings,
                            models, pooled, cycle_fits, rmse, slow_gains, gain_table, configs)
    if tried:
        lines += ['## The tissue structure', '',
                  f'Model {dynamic[0]} fitted with each structure of the tissue state; the lowest '
                  'RMSE is kept (`--tissue` fixes one).', '',
                  '| structure | RMSE [mN] | tissue_stiffness [N/m] | tissue_damping [N s/m] | |',
                  '|---|---|---|---|---|']
        for name, fit in tried.items():
            lines.append(f'| {name} | {1e3 * fit.rmse:.1f} | '
                         f'{fit.values.get("tissue_stiffness", 0.0):.4g} | '
                         f'{fit.values.get("tissue_damping", 0.0):.4g} | '
                         f'{"chosen" if name == chosen else ""} |')
        lines.append('')
    for rec in recordings:
        forces = simulated[rec.name]
        rep.plot_loops(report / f'loops_{rec.name}.png', f'{rec.name}: friction-velocity loops',
                       rec.velocity, rec.measured_friction, forces)
        rep.plot_time(report / f'time_{rec.name}.png', f'{rec.name}: friction', rec.stamps,
                      rec.measured_friction, forces, velocity=rec.velocity)
        rep.plot_residuals(report / f'residuals_{rec.name}.png', f'{rec.name}: residuals',
                           rec.stamps, {m: f - rec.measured_friction for m, f in forces.items()})
        lines += [f'### {rec.name}', '', f'![loops](loops_{rec.name}.png)', '',
                  f'![friction](time_{rec.name}.png)', '',
                  f'![residuals](residuals_{rec.name}.png)',
                  '']
    lines += torque_report(report, recordings, {m: FrictionConfig.from_parameters(
        model_params[m]) for m in models}, pooled)
    if gain_table:
        rep.plot_slow_gain(report / 'slow_observer.png', gain_table, float(a1s or 0.0))
    (report / 'report.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    _write_json(report / 'rmse.json', rmse)
    best = min((m for m in models), key=lambda m: pooled[m].rmse)
    summary = (f'identify: {len(recordings)} bag(s)'
          + (f' ({len(skipped)} left out: {", ".join(o.name for o in skipped)})'
             if skipped else '')
          + f', {sum(r.size for r in recordings)} samples, '
          f'models {", ".join(models)}; lowest RMSE {best} {1e3 * pooled[best].rmse:.1f} mN'
          + (f' (not determined by these bags: {", ".join(pooled[best].undetermined)})'
             if best in dynamic and pooled[best].undetermined else '')
          + (f'; a1s = {a1s:g} 1/s' if slow_gains else '')
          + (f'; tissue {chosen} ('
             + ', '.join(f'{n} {1e3 * f.rmse:.1f} mN' for n, f in tried.items()) + ')'
             if tried else '')
          + f'; {time.monotonic() - started:.1f} s -> {output}, {report / "report.md"}')
    return IdentifyResult(output, report / 'report.md', summary)


def _model_force(rec: ident.Recording, config: FrictionConfig) -> np.ndarray:
    return ident.simulate(rec, config)


def _model_sections(path: Path) -> dict[str, FrictionConfig]:
    """Every friction model in FITTED: the friction_estimator section and the per-model ones."""
    document = yaml.safe_load(path.read_text(encoding='utf-8'))
    found: dict[str, FrictionConfig] = {}
    for model in ident.FIT_MODELS:
        node = rep.model_node_name(model)
        if rep.node_key(document, node) is not None:
            found[model] = FrictionConfig.from_parameters(load_parameter_file(path, node))
    primary = FrictionConfig.from_parameters(load_parameter_file(path, rep.NODE_FRICTION))
    found.setdefault(primary.model, primary)
    return {m: found[m] for m in ident.FIT_MODELS if m in found}


def predict(request: IdentifyRequest) -> IdentifyResult:
    """Score FITTED's models on the bags; write the report.

    Raises:
        ConfigError: Bad options or parameter files.

    """
    started = time.monotonic()
    path, configs, mass = _load(request.params_file)
    models = _model_sections(path)
    if request.model:
        missing = [m for m in request.model if m not in models]
        if missing:
            raise ConfigError(f'{path}: no fitted Model {", ".join(missing)}')
        models = {m: models[m] for m in request.model}
    bags = [_read_bag(p, configs.observer.joint, request.joint_topic, request.wrench_topic,
                      spin=configs.friction.needle_radius > 0.0) for p in request.bags]
    recordings = _recordings(bags, configs, mass)
    rows: dict[str, dict[str, ident.RmseRow]] = {m: {} for m in models}
    outputs = []
    with _progress(len(recordings) * len(models), 'predicting', request.quiet) as bar:
        for bag, rec in zip(bags, recordings, strict=True):
            if float(np.ptp(rec.position)) < ident.MIN_STROKE:
                raise ident.IdentificationError(f'{rec.name}: no motion')
            excluded = ident.cutting_mask(rec, configs.friction)
            if bag.truth_excluded is not None:
                excluded = excluded | bag.truth_excluded[np.isin(bag.wrench_stamps, rec.stamps)]
            forces = {}
            for model, config in models.items():
                forces[model] = ident.simulate(rec, config)
                error = np.where(excluded, np.nan, forces[model] - rec.measured_friction)
                rows[model][rec.name] = ident.rmse_row(rec.velocity_fast, error)
                bar.update(1)
            outputs.append((rec, excluded, forces))
    report = Path(request.report)
    report.mkdir(parents=True, exist_ok=True)
    names = [rec.name for rec in recordings]
    lines = ['# Friction prediction', '',
             f'Parameters: `{request.params_file}`; bags: {", ".join(names)}. RMSE of each model '
             'against the measured interaction force F_int = force.z - m*a outside the cutting '
             'windows (tip advancing into fresh tissue; in simulated bags also where the truth '
             'reports a cutting or tip force).', '',
             '## RMSE (002 Table 6) [mN]', '', rep.prediction_table(rows, names), '',
             '## By velocity range (002 Table 5 form) [mN]', '', rep.rmse_table(rows, names), '',
             '| bag | samples | scored | excluded (cutting) |', '|---|---|---|---|']
    for rec, excluded, _ in outputs:
        lines.append(f'| {rec.name} | {rec.size} | {int((~excluded).sum())} | '
                     f'{int(excluded.sum())} |')
    lines.append('')
    for rec, excluded, forces in outputs:
        rep.plot_time(report / f'predict_{rec.name}.png',
                      f'{rec.name}: interaction force and predicted friction', rec.stamps,
                      rec.measured_friction, forces, ylabel='force [N]', excluded=excluded,
                      velocity=rec.velocity)
        lines += [f'![{rec.name}](predict_{rec.name}.png)', '']
    (report / 'report.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    _write_json(report / 'rmse.json', rows)
    means = ', '.join(f'{m} {1e3 * np.nanmean([r.total for r in per.values()]):.1f}'
                      for m, per in rows.items())
    return IdentifyResult(None, report / 'report.md',
                          f'identify --predict: {len(recordings)} bag(s); mean RMSE [mN]: '
                          f'{means}; {time.monotonic() - started:.1f} s -> '
                          f'{report / "report.md"}')


def _write_json(path: Path, rows: dict[str, dict[str, ident.RmseRow]]) -> None:
    """The RMSE tables [N] for scripts: model -> bag -> total, low, high, samples."""
    table = {model: {bag: {'total': row.total, 'low': row.low, 'high': row.high,
                           'samples': row.samples} for bag, row in per.items()}
             for model, per in rows.items()}
    path.write_text(json.dumps(table, indent=1) + '\n', encoding='utf-8')
