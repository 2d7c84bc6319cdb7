r"""``identify``: fit the friction models and the slow observer to bags; ``--predict`` scores them.

    ros2 run needle_force_estimator identify BAG [BAG ...] --params-file BASE.yaml \\
        --output FITTED.yaml --report DIR [--model III-B --model II ...] [--starts N]
    ros2 run needle_force_estimator identify --predict BAG [BAG ...] \\
        --params-file FITTED.yaml --report DIR

BASE holds what the user knows: the needle mass (``cutting_estimator: mass``), the contact
geometry (``friction_estimator``: ``contact_mode`` fixed or tracked, ``contact_length`` or
``entry_position``/``tissue_thickness``, ``ramp_width``, ``reference_length``) and the observer.
The bags must hold back-and-forth motion with the needle in the tissue. A bag whose tip cuts
fresh tissue somewhere (an insertion, or a calibration stroke that goes deeper than its start)
is scored where the tip is behind its deepest point (``--tip-free`` forces that for every bag).
Without a tissue state in BASE the suite's model fits one (``tissue_stiffness``,
``tissue_damping``, its structure chosen by the fit: ``--tissue``), so FITTED runs the suite's
estimator everywhere. FITTED is BASE plus the fitted values under the nodes' own keys (see
:mod:`needle_force_estimator.identification_report`); it loads unchanged into
``friction_estimator``, ``needle_pipeline`` and ``process_bag``. The report directory gets
``report.md`` (002 Tables 2-5, or Table 6 with ``--predict``) and PNG plots.

With ``--predict``, every fitted model in FITTED runs over each bag; the RMSE against the measured
interaction force is taken outside the cutting windows: where the tip advances into fresh tissue
(contact geometry), and, in simulated bags, where ``/needle/sim/truth`` reports a cutting or tip
force (truth is used for this scoring mask only).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time

# The fits solve many small (n x 7) least-squares steps: threaded BLAS only adds contention
# (3x slower on a busy 2-core machine). Set before numpy loads; an explicit setting wins.
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

from collections.abc import Sequence  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from tqdm import tqdm  # noqa: E402

from needle_common.param_files import load_parameter_file  # noqa: E402
from needle_common.params import ConfigError, check_unknown  # noqa: E402

from .. import bag as bagio  # noqa: E402
from .. import identify as ident  # noqa: E402
from ..core.friction_config import MODELS, FrictionConfig  # noqa: E402
from ..core.observer import slow_fast_response  # noqa: E402
from ..identify import report as rep  # noqa: E402
from ..offline import batch  # noqa: E402
from ..offline.whole_bag import Configs, load_configs  # noqa: E402
from .help_format import DefaultsHelpFormatter  # noqa: E402

TRUTH_TOPIC = '/needle/sim/truth'
#: a1s candidates: 1 to 400 1/s, factor ~1.5 (001 tuned 9 for gelatin, 22 for agar).
SLOW_GAIN_GRID = tuple(float(f'{v:.3g}') for v in np.geomspace(1.0, 400.0, 16))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='identify', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('bags', nargs='+', help='rosbag2 directories (MCAP or sqlite3)')
    parser.add_argument('--params-file', required=True,
                        help='BASE.yaml (identify) or FITTED.yaml (--predict)')
    parser.add_argument('--output', help='FITTED.yaml to write (required unless --predict)')
    parser.add_argument('--report', required=True, help='report directory')
    parser.add_argument('--predict', action='store_true', help='score FITTED on the bags')
    parser.add_argument('--model', action='append', choices=MODELS,
                        help='model to fit (repeat; default all, III-B first). The first is '
                        "the friction_estimator's model in FITTED")
    parser.add_argument('--starts', type=int, default=3,
                        help='starts per pooled fit (>= 1; default: %(default)s)')
    parser.add_argument('--slow-gain', type=float,
                        help='use this a1s instead of choosing it (1/s)')
    parser.add_argument('--no-cycles', action='store_true', help='skip the per-cycle fits')
    parser.add_argument('--no-stribeck', action='store_true',
                        help='fit no Stribeck hump (mu_s = mu_c, alpha = 0): constant-speed '
                        'runs cannot separate one from mu_c')
    parser.add_argument('--tip-free', action='store_true',
                        help='insertion bags: fit on the samples whose tip is behind its '
                        'deepest point (the retraction: friction only); the model runs over the '
                        'whole bag. Chosen by itself for a bag whose tip cuts fresh tissue')
    parser.add_argument('--tissue', choices=('choose', *TISSUE_STRUCTURES), default='choose',
                        help="the tissue state's structure (the suite's model): 'choose' "
                        "(default) fits 'rigid' (none), 'contact' (the tissue along the shaft "
                        "dragged) and 'whole' (dragged as a whole) with the first model and "
                        'keeps the lowest RMSE (the report compares them); a BASE with a '
                        'tissue state or tissue_damping 0 keeps its own')
    parser.add_argument('--joint-topic', default='/needle/joint_states',
                        help='sensor_msgs/JointState topic in the bags')
    parser.add_argument('--wrench-topic', default='/needle/wrench',
                        help='geometry_msgs/WrenchStamped topic in the bags (default: '
                        '%(default)s)')
    parser.add_argument('--workers', type=int,
                        help='read the bags and run the fits in parallel on a Dask LocalCluster '
                        'of N worker processes (also the default when a folder of bags is '
                        'named); a bag that cannot be read is reported by name and the fit '
                        'goes on with the others')
    parser.add_argument('--scheduler', help='run on the Dask scheduler at ADDRESS '
                        '(tcp://host:8786) instead of a LocalCluster')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    return parser


@dataclass
class _Bag:
    name: str
    joint_stamps: np.ndarray
    joint_positions: np.ndarray
    wrench_stamps: np.ndarray
    force_z: np.ndarray
    truth_excluded: np.ndarray | None  # per wrench sample (None: no truth topic)


def _read_bag(path: str, joint: str, joint_topic: str, wrench_topic: str) -> _Bag:
    if not Path(path).exists():
        raise bagio.BagError(f'{path}: no such bag')
    with bagio.BagReader(path, on_warning=lambda text: None) as reader:
        for topic, what in ((wrench_topic, 'wrench'), (joint_topic, 'joint states')):
            if topic not in reader.topics or reader.topics[topic].count == 0:
                raise bagio.BagError(f'{path}: no {what} ({topic}; topics: '
                                     f'{", ".join(sorted(reader.topics)) or "none"})')
        t_joint, q_joint = bagio.read_joint_states(reader, joint_topic, joint)
        t_wrench, force, _ = bagio.read_wrench(reader, wrench_topic)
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
        raise bagio.BagError(f'{path}: {joint_topic} has no joint {joint!r}')
    return _Bag(Path(path).name, t_joint, q_joint, t_wrench, force[:, 2], excluded)


def _check_keys(params_file: str | Path) -> None:
    """Refuse a key no node declares (a misspelt parameter must not be silently ignored)."""
    from ..core.cutting_config import CuttingConfig
    from ..core.observer_config import ObserverConfig

    known = {'velocity_observer': ObserverConfig.parameter_names(),
             'friction_estimator': FrictionConfig.parameter_names(),
             'cutting_estimator': CuttingConfig.parameter_names()}
    for node, names in known.items():
        try:
            values = load_parameter_file(params_file, node)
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


def _recordings(bags: Sequence[_Bag], configs: Configs, mass: float) -> list[ident.Recording]:
    return [ident.make_recording(b.name, b.joint_stamps, b.joint_positions, b.wrench_stamps,
                                 b.force_z, observer_config=configs.observer,
                                 friction_config=configs.friction, mass=mass) for b in bags]


def _progress(total: int, label: str, quiet: bool) -> Any:
    return tqdm(total=total, desc=label, disable=quiet, file=sys.stderr, leave=False)


def _identify(args: argparse.Namespace) -> int:
    started = time.monotonic()
    if not args.output:
        raise ConfigError('--output FITTED.yaml is required (or use --predict)')
    if args.starts < 1:
        raise ConfigError(f'--starts={args.starts}: must be >= 1')
    models = list(dict.fromkeys(args.model or ident.FIT_MODELS))
    base_path, configs, mass = _load(args.params_file)
    base_doc = yaml.safe_load(base_path.read_text(encoding='utf-8'))
    parallel = (args.workers is not None or args.scheduler is not None
                or any(Path(p).is_dir() and not batch.is_bag(Path(p)) for p in args.bags))
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f'--workers={args.workers}: must be >= 1')
    paths = [str(p) for p in batch.find_bags(args.bags)] if parallel else list(args.bags)
    client_context: Any = (batch.dask_client(args.workers, args.scheduler, len(paths))
                           if parallel else contextlib.nullcontext())
    with client_context as client:
        return _fit_and_write(args, started, client, paths, models, base_doc, configs, mass)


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
             tip_free: bool) -> ident.Recording:
    """One bag -> its checked identification recording (module level: a Dask task).

    Raises:
        batch.BagFailedError: The bag cannot be read or is no identification run.

    """
    try:
        bag = _read_bag(path, configs.observer.joint, *topics)
        rec = _recordings([bag], configs, mass)[0]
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
    except (bagio.BagError, ConfigError, ident.IdentificationError) as exc:
        raise batch.BagFailedError(str(exc)) from None
    return rec


#: The tissue structures identify compares (``--tissue``): the BASE's friction section with
TISSUE_STRUCTURES = {
    'rigid': {'tissue_damping': 0.0, 'tissue_stiffness': 0.0},   # no tissue state
    'contact': {'tissue_engagement': 'contact'},  # the tissue along the shaft dragged
    'whole': {'tissue_engagement': 'whole'},      # the whole body dragged
}


def _structures(args: argparse.Namespace, base: FrictionConfig,
                dynamic: Sequence[str]) -> dict[str, FrictionConfig]:
    """The base of each tissue structure to fit: all of them, or the one ``--tissue`` names.

    Only the suite's model has a tissue state (displacement-driven bristles, a dynamic model);
    a BASE that gives one (tissue_damping > 0) or declares the tissue rigid (0) is kept.
    """
    if (not dynamic or not ident.fits_tissue(dynamic[0], base)
            or (args.tissue == 'choose' and base.tissue_damping >= 0.0)):
        return {'base': base}
    names = list(TISSUE_STRUCTURES) if args.tissue == 'choose' else [args.tissue]
    return {n: replace(base, **TISSUE_STRUCTURES[n]) for n in names}  # type: ignore[arg-type]


def _fit(task: tuple[Sequence[ident.Segment], str, dict[str, Any]], base: FrictionConfig,
         stribeck: bool) -> ident.Fit:
    """One fit: (segments, model, fit_model's options) (module level: a Dask task)."""
    segments, model, options = task
    return ident.fit_model(segments, model, base, stribeck=stribeck, **options)


def _fits(client: Any, tasks: list[tuple[Sequence[ident.Segment], str, dict[str, Any]]],
          names: list[str], args: argparse.Namespace, base: FrictionConfig,
          label: str) -> list[ident.Fit]:
    outcomes = _map(client, _fit, tasks, names, base, not args.no_stribeck, quiet=args.quiet,
                    label=label)
    if failed := [o for o in outcomes if not o.ok]:
        raise ident.IdentificationError('; '.join(f'{o.name}: {o.error}' for o in failed))
    return [o.value for o in outcomes]


def _fit_and_write(args: argparse.Namespace, started: float, client: Any, paths: list[str],
                   models: list[str], base_doc: Any, configs: Configs, mass: float) -> int:
    outcomes = _map(client, _prepare, paths, [batch.bag_name(Path(p)) for p in paths], configs,
                    mass, (args.joint_topic, args.wrench_topic), args.tip_free,
                    quiet=args.quiet, label='bags')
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
    a1s = args.slow_gain
    if a1s is not None and not a1s > 0.0:
        raise ConfigError(f'--slow-gain={a1s}: must be > 0')
    if configs.friction.source == 'slow':
        if a1s is None:
            with _progress(len(SLOW_GAIN_GRID), 'a1s', args.quiet) as bar:
                a1s, gain_table = ident.choose_slow_gain(
                    recordings, configs.friction, grid=SLOW_GAIN_GRID, progress=bar.update)
        recordings = [ident.with_slow_gain(rec, a1s) for rec in recordings]
        slow_gains = [a1s, a1s * a1s / 4.0]

    # -- fits: pooled over all bags, then per cycle
    for rec in recordings:
        if rec.tip_free and not args.tip_free:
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
        if not args.no_cycles:
            cycle_fits['karnopp'] = [ident.fit_karnopp_model([c]) for c in cycles]
    # the models' pooled fits are independent of each other, then each cycle's fit starts from
    # its model's pooled optimum (the spread of the cycles about it: a cycle alone may prefer
    # another, unphysical trade-off of the LuGre parameters)
    # the tissue's structure (rigid, dragged along the contact, dragged as a whole): each
    # fitted with the first dynamic model, the lowest RMSE chosen (BASE may fix it)
    structures = _structures(args, configs.friction, dynamic)
    tried: dict[str, ident.Fit] = {}
    if len(structures) > 1:
        for name, base in structures.items():
            tried[name], = _fits(client, [(everything, dynamic[0], {
                'n_starts': args.starts, 'start': pooled_start})], [f'{dynamic[0]} {name}'],
                args, base, f'tissue {name}')
        chosen = min(tried, key=lambda n: tried[n].rmse)
        configs = Configs(configs.observer, structures[chosen], configs.cutting)
    fits = _fits(client, [(everything, m, {'n_starts': args.starts, 'start': pooled_start})
                          for m in dynamic[1 if tried else 0:]],
                 [f'{m} pooled' for m in dynamic[1 if tried else 0:]], args,
                 configs.friction, 'pooled fits')
    if tried:
        fits = [tried[chosen], *fits]
    pooled.update(zip(dynamic, fits, strict=True))
    if not args.no_cycles and cycles:
        tasks = [([cycle], m, {'starts': [pooled[m].values]}) for m in dynamic for cycle in cycles]
        names = [f'{m} cycle {k + 1}' for m in dynamic for k in range(len(cycles))]
        fits = _fits(client, tasks, names, args, configs.friction, 'cycle fits')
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
    output = Path(args.output)
    report = Path(args.report)
    report.mkdir(parents=True, exist_ok=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    rep.write_document(document, output, _header(args, [r.name for r in recordings], models[0],
                                                         slow_gains))
    lines = _identify_report(args, recordings, models, pooled, cycle_fits, rmse, slow_gains,
                             gain_table, configs)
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
    if gain_table:
        rep.plot_slow_gain(report / 'slow_observer.png', gain_table, float(a1s or 0.0))
    (report / 'report.md').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    _write_json(report / 'rmse.json', rmse)
    best = min((m for m in models), key=lambda m: pooled[m].rmse)
    print(f'identify: {len(recordings)} bag(s)'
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
    return 0


def _model_force(rec: ident.Recording, config: FrictionConfig) -> np.ndarray:
    return ident.simulate(rec, config)


def _header(args: argparse.Namespace, bags: Sequence[str], primary: str,
            slow_gains: list[float] | None) -> str:
    gains = f'slow_gains [{slow_gains[0]:g}, {slow_gains[1]:g}]' if slow_gains else 'observer kept'
    return (f'Written by identify from {", ".join(bags)}\n'
            f'(BASE {Path(args.params_file).name}); friction_estimator: Model {primary}; '
            f'{gains}.\n'
            'friction_estimator_<model> sections: the other fitted models, for a node run as\n'
            '  --ros-args -r __node:=friction_estimator_model_ii --params-file THIS.yaml')


def _identify_report(args: argparse.Namespace, recordings: Sequence[ident.Recording],
                     models: Sequence[str], pooled: dict[str, ident.Fit],
                     cycle_fits: dict[str, list[ident.Fit]],
                     rmse: dict[str, dict[str, ident.RmseRow]], slow_gains: list[float] | None,
                     gain_table: list[tuple[float, float]], configs: Configs) -> list[str]:
    names = [rec.name for rec in recordings]
    lines = ['# Friction identification', '',
             f'Bags: {", ".join(names)}. BASE: `{args.params_file}`. Output: `{args.output}`.',
             f'Velocity driving the models: `{configs.friction.source}`; contact mode '
             f'`{configs.friction.contact_mode}`; needle mass {recordings[0].mass:g} kg.',
             'Fit: output error of the simulated friction (the nodes\' kernel) against '
             'F_int = force.z - m*a, scipy least_squares under physical bounds, starts from the '
             f'data ({args.starts} starts). Pooled = all bags at once: the values written to the '
             'parameter file; per cycle = each motion cycle fitted alone from the pooled values '
             '(mean +- std over the cycles, as 002 Tables 2-4).', '']
    if slow_gains:
        response = []
        for rec in recordings:
            period = float(np.median(np.diff(rec.joint_stamps)))
            frequency = ident.excitation_frequency(rec)
            gain, phase = slow_fast_response(frequency, period, rec.observer_config.fast_gains,
                                             slow_gains)
            response.append(f'| {rec.name} | {frequency:.4g} | {1.0 - gain:.4f} | '
                            f'{-np.degrees(phase):.3f} |')
        lines += ['## Slow observer (001)', '',
                  f'a1s = {slow_gains[0]:g} 1/s, a2s = a1s^2/4 = {slow_gains[1]:g} 1/s^2: the '
                  'value '
                  'of the grid whose v_s lets Model II match the measured friction best (a loop '
                  'that tissue motion widens around the origin cannot be matched by a LuGre model '
                  "of the relative velocity: 001's loop centred on the origin).", '',
                  *(['The best a1s is the top of the grid: the tissue barely moves (v_s follows '
                     'the '
                     'needle velocity, no tissue-motion compensation needed).', '']
                    if gain_table and slow_gains[0] >= max(a for a, _ in gain_table) else []),
                  '| bag | excitation [Hz] | attenuation 1 - abs(H) | phase delay [deg] |',
                  '|---|---|---|---|', *response, '']
        if gain_table:
            lines += ['| a1s [1/s] | ' + ' | '.join(f'{a:g}' for a, _ in gain_table) + ' |',
                      '|---|' + '---|' * len(gain_table),
                      '| Model II RMSE [mN] | '
                      + ' | '.join(f'{1e3 * r:.1f}' for _, r in gain_table)
                      + ' |', '', '![slow observer](slow_observer.png)', '']
    lines += ['## Parameters (002 Tables 2-4)', '']
    for model in models:
        names_m = ident.fitted_names(model, configs.friction)
        lines += [rep.parameter_table(f'Model {model}', names_m, pooled[model].values,
                                      [f.values for f in cycle_fits[model]]), '',
                  f'Pooled fit RMSE {1e3 * pooled[model].rmse:.2f} mN over '
                  f'{pooled[model].samples} samples ('
                  + (f'{pooled[model].starts} starts, {pooled[model].evaluations} simulations'
                     if pooled[model].evaluations else 'linear least squares, 002') + ').', '']
    lines += ['## How well the bags determine the parameters', '',
              f'Near-optimal starts: those within {100 * ident.NEAR_OPTIMUM:g} % of the best '
              'RMSE (with one start, or one near-optimal start, both ends are its value). '
              'Correlation: of the parameter with the one it trades off against most at the '
              'optimum, from the residuals\' Jacobian (parameters at a bound left out; mu_s '
              'stands for the hump mu_s - mu_c). A parameter is **not determined** when its '
              f'near-optimal values differ by more than {ident.WIDE_SPREAD:g} times or its '
              f'correlation is beyond {ident.STRONG_CORRELATION:g}: other values fit these bags '
              'as well, and may not predict other motions. Record motion that excites it '
              '(reversals and holds for sigma0, sigma1 and the tissue state; several speeds '
              'for sigma2 and the Stribeck hump) or fix it in BASE.', '']
    for model in models:
        if pooled[model].spread:
            lines += [rep.determination_table(f'Model {model}', pooled[model]), '']
    lines += ['## RMSE of the pooled fits (002 Table 5) [mN]', '',
              'Low range: |v_f| <= 0.5 v_max of the bag; high range: the rest.', '',
              rep.rmse_table({m: rmse[m] for m in models}, names), '']
    return lines


def _model_sections(path: Path) -> dict[str, FrictionConfig]:
    """Every friction model in FITTED: the friction_estimator section and the per-model ones."""
    document = yaml.safe_load(path.read_text(encoding='utf-8'))
    found: dict[str, FrictionConfig] = {}
    for model in ident.FIT_MODELS:
        node = rep.model_node_name(model)
        if rep._node_key(document, node) is not None:
            found[model] = FrictionConfig.from_parameters(load_parameter_file(path, node))
    primary = FrictionConfig.from_parameters(load_parameter_file(path, rep.NODE_FRICTION))
    found.setdefault(primary.model, primary)
    return {m: found[m] for m in ident.FIT_MODELS if m in found}


def _predict(args: argparse.Namespace) -> int:
    started = time.monotonic()
    path, configs, mass = _load(args.params_file)
    models = _model_sections(path)
    if args.model:
        missing = [m for m in args.model if m not in models]
        if missing:
            raise ConfigError(f'{path}: no fitted Model {", ".join(missing)}')
        models = {m: models[m] for m in args.model}
    bags = [_read_bag(p, configs.observer.joint, args.joint_topic, args.wrench_topic)
            for p in args.bags]
    recordings = _recordings(bags, configs, mass)
    rows: dict[str, dict[str, ident.RmseRow]] = {m: {} for m in models}
    outputs = []
    with _progress(len(recordings) * len(models), 'predicting', args.quiet) as bar:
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
    report = Path(args.report)
    report.mkdir(parents=True, exist_ok=True)
    names = [rec.name for rec in recordings]
    lines = ['# Friction prediction', '',
             f'Parameters: `{args.params_file}`; bags: {", ".join(names)}. RMSE of each model '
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
    summary = ', '.join(f'{m} {1e3 * np.nanmean([r.total for r in per.values()]):.1f}'
                        for m, per in rows.items())
    print(f'identify --predict: {len(recordings)} bag(s); mean RMSE [mN]: {summary}; '
          f'{time.monotonic() - started:.1f} s -> {report / "report.md"}')
    return 0


def _write_json(path: Path, rows: dict[str, dict[str, ident.RmseRow]]) -> None:
    """The RMSE tables [N] for scripts: model -> bag -> total, low, high, samples."""
    table = {model: {bag: {'total': row.total, 'low': row.low, 'high': row.high,
                           'samples': row.samples} for bag, row in per.items()}
             for model, per in rows.items()}
    path.write_text(json.dumps(table, indent=1) + '\n', encoding='utf-8')


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator identify``."""
    args = _parser().parse_args(argv)
    try:
        return _predict(args) if args.predict else _identify(args)
    except (bagio.BagError, ConfigError, ident.IdentificationError, OSError,
            yaml.YAMLError, batch.BagFailedError, batch.BatchError) as exc:
        print(f'identify: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
