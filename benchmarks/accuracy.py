"""Tip-force accuracy: the paper configuration against the suite's default, on every reference bag.

Every bag under ``bags/`` that carries ``/needle/sim/truth`` is run offline through the estimator
core that ``process_bag`` runs (:func:`needle_force_estimator.offline.whole_bag.estimate`, the
same code, with process_bag's default velocity and, in the ``'detected'`` contact mode, its entry
at the puncture itself), once with the paper-faithful parameters (``paper_*.yaml``) and once with
the suite's: the preset identify fitted under the suite's model, the default (``gellan_*.yaml``
from the identification bags, ``porcine_liver.yaml`` from the insertions' retractions,
``porcine_tissue.yaml`` from the calibration strokes; no simulator value enters them). Printed
per bag and configuration:

* friction RMSE [mN] (``CuttingForce.friction_force`` against truth ``friction_force``);
* tip-force RMSE [mN] per truth phase (``CuttingForce.cutting_force`` against truth
  ``cutting_force + puncture_force``: the force on the tip), and over all samples;
* the largest tip-force error [mN] within 0.5 s after a reversal or a stop of the needle;
* the new estimator with the live pipeline's causal velocity ("causal": what
  ``needle_pipeline`` computes when no sample is lost; the pipeline runs the same core). Its
  velocity terms take the encoder velocity (``velocity_filter`` 2 ms, as the porcine presets):
  with it the bristle damping rate from the velocity (``damping_rate: velocity``) beats the
  state's own step on every Gellan bag, so both forms keep ``velocity``;
* the physical values alone ("values"): the papers' friction values, contact geometry and
  needle mass with every option the suite's default, what a user who knows only the physics
  gets (no tissue state: the tissue choice between the papers' model and the rigid tissue's);
* the floor: the same friction model driven by the truth ``relative_velocity`` (and, for the
  displacement-driven bristle, the truth relative displacement), a scoring device only this
  benchmark uses; its friction RMSE and its all-phase tip RMSE. The ratio table gives the
  paper's friction RMSE over the floor's too: the improvement the same model would reach with
  a perfect relative velocity (below 4x, the 4x target needs more than the velocity: the
  tissue state, or a model beyond the papers' friction).

Last, per bag, the targets (every figure relative to what the recording lets any estimator
reach): the suite's estimator within 1.5x of the floor offline and 2x live in friction and tip
force, and never more than 10 % worse than the papers' estimator in friction, tip force or any
phase; "met", or each target missed with its figure.

By default everything runs offline: the "causal" row is the live pipeline's computation on the
recorded inputs, and ``--demo BAG`` scores a `make demo` recording's own live estimates ("live"
row) beside both presets run offline on its inputs. ``--live`` runs the live pipeline instead:
``needle_pipeline`` (``use_sim_time``, the configuration written as the three nodes' sections)
fed by ``bag_player`` in real time (``--wait-topics`` of the pipeline's inputs), once with the
paper and once with the new configuration (its live form, the "causal" one), scored from the
CuttingForce messages that arrived, the offline floor beside each; it takes each bag's duration
twice, so ``--bags`` picks a subset.

    python benchmarks/accuracy.py [BAG ...] [--demo bags/demo/porcine_tissue_...]
    python benchmarks/accuracy.py --live --bags identification_case1 insert_12mm_s
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import cumulative_trapezoid

from needle_force_estimator.bag import BagError, BagReader, read_joint_states, read_wrench
from needle_force_estimator.core import friction
from needle_force_estimator.offline import evaluation
from needle_force_estimator.offline import whole_bag as offline

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'src' / 'needle_force_estimator' / 'config'
PHASES = list(evaluation.PHASES)
rms = evaluation.rms

TRACKED = {'contact_mode': 'tracked', 'entry_position': 0.0, 'tissue_thickness': 0.076}
#: a fresh insertion: no shaft inside until the surface is punctured, the entry detected
DETECTED = {**TRACKED, 'contact_mode': 'detected'}
#: the 18 G needle's outer radius [m] (002's needle A, the spin bags' needle): the spin-aware
#: friction (needle_radius; 0 = the spin-blind model)
SPIN = {'needle_radius': 0.635e-3}
#: bag -> (paper parameter file, overrides for that bag's set-up: both configurations)
BAG_CONFIGS: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {
    'identification_case1': ('paper_case1.yaml', {}),
    'identification_case2': ('paper_case2.yaml', {}),
    'identification_case3': ('paper_case3.yaml', {}),
    'identification_case4': ('paper_case4.yaml', {}),
    # a slab that does not move, scored with the physical values alone (the defaults' choice)
    'identification_rigid': ('paper_case1.yaml', {}),
    # prediction: the needle moves inside the 76 mm phantom, whose surface is at insertion
    # position 0 (the set-up), so the contact length varies
    'prediction_solid': ('paper_case1.yaml', {'friction': TRACKED}),
    'prediction_dashed': ('paper_case1.yaml', {'friction': TRACKED}),
    # velocity-modulated: into fresh Gellan from its surface at 0; the tip presses it down
    # ~18 mm before the puncture, until which no shaft is inside
    'velocity_modulated': ('paper_case1.yaml', {'friction': DETECTED}),
    'insert_1mm_s': ('paper_porcine_liver.yaml', {}),
    'insert_12mm_s': ('paper_porcine_liver.yaml', {}),
    'insert_25mm_s': ('paper_porcine_liver.yaml', {}),
    # the same insertion on a robot with 500 Hz joints, 100 Hz wrench and a 1 um encoder
    'insert_12mm_s_500hz': ('paper_porcine_liver.yaml', {}),
    # ... and on another tissue (dragged between the bank's grid points) with a 30 g needle
    'insert_dragged_500hz': ('paper_porcine_liver.yaml', {'cutting': {'mass': 0.030}}),
    # porcine tissue: the demo's profile, and the calibration strokes (the needle starts in a
    # pierced track from the surface at 0: the contact is tracked, nothing to detect)
    'insert_porcine_tissue': ('paper_porcine_tissue.yaml', {}),
    # a firmer porcine tissue, scored with the physical values alone (the defaults' choice)
    'insert_porcine_firm': ('paper_porcine_tissue.yaml', {}),
    'calibration_porcine_tissue': ('paper_porcine_tissue.yaml', {'friction': {
        **TRACKED, 'tissue_thickness': 0.12}}),
    # 000's linear, rotational (2 rev/s) and oscillatory rotation into rigid porcine tissue,
    # the 18 G needle's radius given (the spin-aware friction), scored with the physical values
    'insert_porcine_rigid': ('paper_porcine_tissue.yaml', {'friction': SPIN}),
    'insert_porcine_spin': ('paper_porcine_tissue.yaml', {'friction': SPIN}),
    'insert_porcine_spin_oscillating': ('paper_porcine_tissue.yaml', {'friction': SPIN}),
}
#: The spin bags (``--spin``: spin-aware against spin-blind against the floor, per phase).
SPIN_BAGS = ('insert_porcine_rigid', 'insert_porcine_spin', 'insert_porcine_spin_oscillating')
#: The papers' velocity offline too (the published estimator is causal).
PAPER = {'observer': {'offline_velocity': 'causal'}}


def read_bag(path: Path) -> dict[str, np.ndarray]:
    """Estimator inputs and truth columns of a reference bag."""
    with BagReader(path) as reader:
        t_joint, q_joint = read_joint_states(reader, '/needle/joint_states',
                                             'needle_insertion')
        try:
            t_rotation, rotation = read_joint_states(reader, '/needle/joint_states',
                                                     'needle_rotation')
        except BagError:  # no rotation joint: no spin
            t_rotation, rotation = np.zeros(0), np.zeros(0)
        t_wrench, force, torque = read_wrench(reader, '/needle/wrench')
        decode = reader.decoder('needle_msgs/msg/InsertionTruth')
        fields = ('needle_velocity', 'relative_velocity', 'friction_force', 'cutting_force',
                  'puncture_force', 'phase', 'contact_length', 'tip_depth')
        fields += ('friction_torque', 'needle_spin_rate')  # 0 in the bags made before them
        rows = [(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                 *(float(getattr(msg, f, 0.0)) for f in fields))
                for msg in (decode(m.data) for m in reader.messages(['/needle/sim/truth']))]
    truth = np.array(rows)
    same = t_rotation.size == t_joint.size and np.array_equal(t_rotation, t_joint)
    out = {'t_joint': t_joint, 'q_joint': q_joint, 't_wrench': t_wrench, 'force_z': force[:, 2],
           't_truth': truth[:, 0], 'torque_z': torque[:, 2],
           'r_joint': rotation if same else np.full(t_joint.size, np.nan)}
    out.update({f: truth[:, i + 1] for i, f in enumerate(fields)})
    return out


def score(bag: dict[str, np.ndarray], est: offline.Estimates) -> dict[str, float]:
    """Errors [mN] of one run against the truth (rows matched by wrench/truth stamp).

    process_bag's scoring (:func:`evaluation.run_errors`): one place.
    """
    cut = est.cutting
    if not np.array_equal(np.round(bag['t_wrench'], 9), np.round(bag['t_truth'], 9)):
        raise SystemExit('accuracy: truth and wrench stamps differ')
    return evaluation.run_errors(bag, cut.cutting_force, cut.friction_force, cut.valid,
                                 friction_std=cut.friction_force_std,
                                 cutting_std=cut.cutting_force_std)


def floor(bag: dict[str, np.ndarray], configs: offline.Configs, est: offline.Estimates
          ) -> dict[str, float]:
    """The same friction model driven by the truth relative velocity (scoring device only)."""
    t = bag['t_truth']
    v_rel = bag['relative_velocity']
    cfg = configs.friction
    # contact as the estimate used it (the floor isolates the velocity, not the contact)
    stamps = bag['t_joint'][est.joint_valid]
    ok = np.isfinite(est.friction.contact_length)
    contact = np.interp(t, stamps[ok], est.friction.contact_length[ok])
    # truth relative velocity and its integral (the relative displacement); no tissue state:
    # the truth relative motion already holds the tissue's
    relative_position = cumulative_trapezoid(v_rel, t, initial=0.0)
    # a spinning needle: the truth spin rate's integral (the tangential slip is omega r)
    spin_angle = cumulative_trapezoid(bag['needle_spin_rate'], t, initial=0.0)
    cfg = dataclasses.replace(cfg.still_tissue(), displacement_deadband=0.0)  # tissue: rigid
    fr = friction.run(t, v_rel, contact, cfg, position=relative_position, rotation=spin_angle)
    cut = est.cutting
    tip_truth = bag['cutting_force'] + bag['puncture_force']
    tip = cut.interaction_force - fr.force
    tip_error = np.where(cut.valid, tip - tip_truth, np.nan)
    out = {'friction': rms(fr.force - bag['friction_force']), 'tip all': rms(tip_error)}
    for code, name in enumerate(PHASES):
        mask = bag['phase'] == code
        out[f'tip {name}'] = rms(tip_error[mask]) if mask.any() else float('nan')
    return out


#: The suite's configuration of each bag: a preset fitted by identify under the suite's model
#: (Gellan: gellan_*.yaml from the identification bags; the insertion bags: porcine_liver.yaml)
NEW_FILES = {'identification_case1': 'gellan_a_needle_a.yaml',
             'identification_case2': 'gellan_a_needle_b.yaml',
             'identification_case3': 'gellan_b_needle_a.yaml',
             'identification_case4': 'gellan_b_needle_b.yaml',
             # the physical values alone: CONFIG / an absolute path is that path
             'identification_rigid': str(ROOT / 'bags' / 'physical_case1.yaml'),
             'prediction_solid': 'gellan_a_needle_a.yaml',
             'prediction_dashed': 'gellan_a_needle_a.yaml',
             'velocity_modulated': 'gellan_a_needle_a.yaml',
             'insert_1mm_s': 'porcine_liver.yaml', 'insert_12mm_s': 'porcine_liver.yaml',
             'insert_25mm_s': 'porcine_liver.yaml', 'insert_12mm_s_500hz': 'porcine_liver.yaml',
             'insert_dragged_500hz': 'porcine_liver.yaml',
             'insert_porcine_tissue': 'porcine_tissue.yaml',
             'insert_porcine_firm': str(ROOT / 'bags' / 'physical_porcine_tissue.yaml'),
             'calibration_porcine_tissue': 'porcine_tissue.yaml',
             **{name: str(ROOT / 'bags' / 'physical_porcine_tissue.yaml') for name in SPIN_BAGS}}


def recorded_estimates(path: Path, n_wrench: int) -> offline.Estimates | None:
    """The estimates a live run recorded in the bag (``/needle/cutting_force``); None if none."""
    with BagReader(path) as reader:
        if '/needle/cutting_force' not in reader.topics:
            return None
        t_wrench, _, _ = read_wrench(reader, '/needle/wrench')
        decode = reader.decoder('needle_msgs/msg/CuttingForce')
        rows = {msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec: msg
                for msg in (decode(m.data) for m in reader.messages(['/needle/cutting_force']))}
    return estimates_of(rows, t_wrench)


def estimates_of(rows: dict[int, Any], t_wrench: np.ndarray) -> offline.Estimates:
    """CuttingForce messages (by stamp [ns]) as Estimates, one row per wrench sample.

    Rows are matched to the wrench samples by stamp; only the fields :func:`score` reads are
    filled (a wrench sample without an estimate is not valid).
    """
    from needle_force_estimator.core.cutting_batch import CuttingSeries

    n_wrench = t_wrench.size
    keys = np.round(t_wrench * 1e9).astype(np.int64)
    nan = np.full(n_wrench, np.nan)
    cut, fric, inter = nan.copy(), nan.copy(), nan.copy()
    fric_std, cut_std = nan.copy(), nan.copy()
    valid = np.zeros(n_wrench, dtype=bool)
    for j, key in enumerate(keys.tolist()):
        msg = rows.get(key)
        if msg is not None:
            cut[j], fric[j], inter[j], valid[j] = (msg.cutting_force, msg.friction_force,
                                                   msg.interaction_force, True)
            # (a recording made before the 1-sigma fields has none: NaN, no band scored)
            fric_std[j] = getattr(msg, 'friction_force_std', np.nan)
            cut_std[j] = getattr(msg, 'cutting_force_std', np.nan)
    zeros = np.zeros(n_wrench)
    series = CuttingSeries(cut, inter, zeros, fric, zeros.astype(np.uint8), zeros, zeros,
                           zeros.astype(bool), zeros.astype(np.uint32), zeros,
                           zeros.astype(bool), zeros.astype(np.uint8), valid, fric_std,
                           cut_std)
    none: Any = None  # score() reads only the cutting series
    return offline.Estimates(np.zeros(0, dtype=bool), none, np.zeros(0, dtype=bool), none,
                             series, None)


def parameter_file(configs: offline.Configs, path: Path) -> Path:
    """Write a configuration as the three nodes' sections (needle_pipeline takes them)."""
    import yaml

    nodes = {'velocity_observer': configs.observer, 'friction_estimator': configs.friction,
             'cutting_estimator': configs.cutting}
    document = {f'/**/{node}': {'ros__parameters': cfg.to_parameters()}
                for node, cfg in nodes.items()}
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding='utf-8')
    return path


class LiveProbe:
    """needle_pipeline (ROS time) fed by bag_player in real time; a probe keeps its estimates."""

    def __init__(self, ros: Any, workdir: Path) -> None:
        """Subscribe to ``/needle/cutting_force`` in ``ros`` (a tests/ros_harness RosContext)."""
        from needle_msgs.msg import CuttingForce

        from ros_harness import reliable_qos

        self.ros = ros
        self.workdir = workdir
        self.rows: dict[int, Any] = {}
        self.runs = 0
        self.node = ros.node('accuracy_probe', namespace='needle')
        self.node.create_subscription(CuttingForce, 'cutting_force', self._keep,
                                      reliable_qos(50000))

    def _keep(self, msg: Any) -> None:
        self.rows[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg

    def run(self, path: Path, configs: offline.Configs, t_wrench: np.ndarray
            ) -> tuple[offline.Estimates, str]:
        """Play the bag once through a fresh pipeline; the estimates and what arrived."""
        from ros_harness import RosProcess

        self.runs += 1
        params = parameter_file(configs, self.workdir / f'run{self.runs}.yaml')
        self.rows = {}
        ros = self.ros
        with RosProcess('needle_force_estimator', 'needle_pipeline', ros_args=[
                '-p', 'use_sim_time:=true', '--params-file', str(params)]) as pipeline:
            # the player starts once this probe sees the pipeline's output and the pipeline
            # subscribes to what it plays (estimates published before either are lost)
            if not ros.spin_until(
                    lambda: self.node.count_publishers('/needle/cutting_force') >= 1, 60.0):
                raise SystemExit(f'accuracy: no needle_pipeline:\n{pipeline.output()[-2000:]}')
            with RosProcess('needle_force_estimator', 'bag_player', [
                    str(path), '--wait-topics', '/needle/joint_states', '/needle/wrench',
                    '--delay', '1.0']) as player:
                duration = float(t_wrench[-1] - t_wrench[0])
                if not ros.spin_until(lambda: player.returncode is not None,
                                      90.0 + 2.0 * duration) or player.returncode != 0:
                    raise SystemExit(f'accuracy: bag_player failed:\n{player.output()[-2000:]}'
                                     f'\n{pipeline.output()[-2000:]}')
            last = -1
            while len(self.rows) < t_wrench.size and len(self.rows) != last:
                last = len(self.rows)  # until the pipeline's last estimates arrived
                ros.spin_for(1.0)
        return estimates_of(self.rows, t_wrench), f'{len(self.rows)}/{t_wrench.size} estimates'


#: What a user who knows only the physics writes: the friction model and values, the contact
#: geometry, the needle mass (the "values" row: everything else the defaults)
PHYSICAL = {'friction': ('model', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha',
                         'shape_exponent', 'ramp_width', 'reference_length', 'karnopp_coulomb',
                         'karnopp_viscous', 'contact_mode', 'contact_length', 'entry_position',
                         'tissue_thickness', 'needle_radius'),
            'cutting': ('mass',)}


def configure(name: str, label: str) -> offline.Configs:
    """The paper, new, new-causal (the live pipeline's velocity) or physical-values-alone
    ("values": the papers' physical values, the suite's defaults) configuration of a bag."""
    file, overrides = BAG_CONFIGS[name]
    if label in ('values', 'vcausal'):
        paper = offline.load_configs(CONFIG / file)
        if label == 'vcausal':  # the physical values with the live pipeline's velocity
            overrides = {**overrides, 'observer': {**overrides.get('observer', {}),
                                                   'offline_velocity': 'causal'}}
        physical = {stage: {key: getattr(getattr(paper, stage), key)
                            for key in PHYSICAL.get(stage, ())}
                    for stage in ('observer', 'friction', 'cutting')}
        return offline.Configs(**{stage: type(getattr(paper, stage))(**{
            **physical[stage], **overrides.get(stage, {})})
            for stage in ('observer', 'friction', 'cutting')})
    if label != 'paper':
        configs = offline.load_configs(CONFIG / NEW_FILES[name])
        if label == 'causal':  # the live pipeline's velocity, the preset's damping rate
            overrides = {**overrides, 'observer': {'offline_velocity': 'causal'}}
    else:
        configs = offline.load_configs(CONFIG / file)
        overrides = {stage: {**overrides.get(stage, {}), **PAPER.get(stage, {})}
                     for stage in ('observer', 'friction', 'cutting')}
    return offline.Configs(**{stage: dataclasses.replace(getattr(configs, stage),
                                                         **overrides.get(stage, {}))
                              for stage in ('observer', 'friction', 'cutting')})


def run_config(bag: dict[str, np.ndarray], configs: offline.Configs
               ) -> tuple[dict[str, float], dict[str, float]]:
    est = offline.estimate(configs, bag['t_joint'], bag['q_joint'], bag['t_wrench'],
                           bag['force_z'], rotation=bag['r_joint'])
    return score(bag, est), floor(bag, configs, est)


COLUMNS = ['friction', 'tip all', *(f'tip {p}' for p in PHASES), 'event peak']


def bag_cell(name: str) -> str:
    """The bag column of every table (27 characters and a space): a demo by its stamp."""
    text = f'demo {Path(name[5:]).name[-15:]}' if name.startswith('demo:') else name[-27:]
    return f'{text:<27} '


def row(name: str, label: str, result: dict[str, float], fl: dict[str, float] | None,
        note: str = '') -> str:
    """One table line: the errors of a run, the floor beside it."""
    cells = ''.join(f'{result[c]:>11.1f}' for c in COLUMNS)
    floor_cells = f'{fl["friction"]:>10.1f}{fl["tip all"]:>10.1f}' if fl is not None else ''
    cover = f'{result.get("cover fr", np.nan):>9.0f}%{result.get("cover tip", np.nan):>8.0f}%'
    return f'{bag_cell(name)}{label:<7}{cells}{floor_cells}{cover}{note}'


RATIO_KEYS = ('friction', 'tip all', 'event peak')
#: The targets every reference bag is held to, relative to what is observable: the suite's
#: estimator within these factors of the floor (the same friction model driven by the true
#: relative velocity) in friction and tip force, offline and live ...
FLOOR_TARGETS = {'offline': 1.5, 'live': 2.0}
#: ... and never worse than the papers' estimator by more than this factor, in friction, the
#: tip force over all samples and in every phase of the truth.
PAPER_MARGIN = 1.1
#: Differences below this [mN] are no worse (a phase of a few samples, the sensor's noise).
NOISE_FLOOR = 1.0
#: one bag's results for the acceptance: name, paper, {'offline'|'live': new}, new's floor
Check = tuple[str, dict[str, float], dict[str, dict[str, float]], dict[str, float]]


def ratio(a: float, b: float) -> float:
    """a / b, NaN where b is 0 (a bag without an event has no event peak)."""
    return a / b if b else float('nan')


def ratio_header(suffixes: list[str]) -> str:
    """Header of the ratio table: paper / new per run (suffix), then the floor ratios."""
    cells = [f'{c}{suffix}' for suffix in suffixes for c in ('fr', 'tip', 'peak')]
    return f'{"bag":<28}' + ''.join(f'{c:>10}' for c in (*cells, 'new/floor', 'paper/fl'))


def ratio_line(name: str, paper: dict[str, float], runs: list[dict[str, float]],
               fl_new: dict[str, float]) -> str:
    """paper / run for each run (friction, tip, event peak), new / floor and paper / floor."""
    cells = ''.join(f'{ratio(paper[c], run[c]):>9.1f}x' for run in runs for c in RATIO_KEYS)
    return (f'{bag_cell(name)}{cells}{ratio(runs[0]["friction"], fl_new["friction"]):>9.2f}x'
            f'{ratio(paper["friction"], fl_new["friction"]):>9.1f}x')


def shortfalls(paper: dict[str, float], runs: dict[str, dict[str, float]],
               fl_new: dict[str, float]) -> list[str]:
    """The targets one bag misses, e.g. ``'live friction 2.31x the floor > 2x'``."""
    missed = []
    for kind, run in runs.items():
        for key in ('friction', 'tip all'):
            over = ratio(run[key], fl_new[key])
            if not over <= FLOOR_TARGETS[kind]:
                missed.append(f'{kind} {key} {over:.2f}x the floor > {FLOOR_TARGETS[kind]:g}x')
        for key in ('friction', 'tip all', *(f'tip {p}' for p in PHASES)):
            if not np.isfinite(paper[key]):  # a phase this bag does not have
                continue
            if run[key] > PAPER_MARGIN * paper[key] and run[key] - paper[key] > NOISE_FLOOR:
                missed.append(f'{kind} {key} {run[key]:.1f} > {PAPER_MARGIN:g} x paper '
                              f'{paper[key]:.1f} mN')
    return missed


def print_acceptance(checks: list[Check], *, offline: bool) -> None:
    """The targets per bag and phase: met, or the targets missed."""
    runs = ('offline (zero-lag) and live (the causal row: the live pipeline\'s computation)'
            if offline else 'the live runs')
    print(f'\ntargets on {runs}: friction and tip force within '
          f'{FLOOR_TARGETS["offline"]:g}x of the floor offline, {FLOOR_TARGETS["live"]:g}x live; '
          f'never above {PAPER_MARGIN:g}x the papers\' estimator (friction, tip force, every '
          'phase)')
    for name, paper, runs_, fl_new in checks:
        missed = shortfalls(paper, runs_, fl_new)
        print(bag_cell(name) + ('met' if not missed else 'missed: ' + '; '.join(missed)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='*', help='bag names under bags/ (default: all)')
    parser.add_argument('--bags', dest='subset', nargs='+', default=[], metavar='BAG',
                        help='bag names under bags/ (the same as the positional names)')
    parser.add_argument('--demo', action='append', default=[], metavar='BAG',
                        help='also score a `make demo` recording (porcine_tissue preset): '
                        'the live estimates it holds, and both presets offline')
    parser.add_argument('--live', action='store_true',
                        help='run needle_pipeline fed by bag_player (real time, ROS time) for '
                        'the paper and the new configuration instead of the offline runs')
    parser.add_argument('--spin', action='store_true',
                        help='the spin bags: spin-aware against spin-blind friction and the '
                        'floor, per phase, offline and causal')
    parser.add_argument('--friction-scale', type=float, default=1.0, metavar='S',
                        help='--spin: the friction values x S (the normal load off)')
    args = parser.parse_args(argv)
    chosen = [*args.bags, *args.subset]
    if args.spin:
        return spin_main(chosen or [n for n in SPIN_BAGS if (ROOT / 'bags' / n).is_dir()],
                         args.friction_scale)
    unknown = [n for n in chosen if n not in BAG_CONFIGS]
    if unknown:
        print(f'accuracy: unknown bag {", ".join(unknown)} (known: {", ".join(BAG_CONFIGS)})',
              file=sys.stderr)
        return 2
    names = chosen or ([] if args.demo else
                       [name for name in BAG_CONFIGS if (ROOT / 'bags' / name).is_dir()])
    for demo in args.demo:
        key = f'demo:{demo}'
        BAG_CONFIGS[key] = ('paper_porcine_tissue.yaml', {})
        NEW_FILES[key] = 'porcine_tissue.yaml'
        names.append(key)
    if args.live:
        return live_main(names)
    header = f'{"bag":<28}{"config":<7}' + ''.join(f'{c.replace("tip ", ""):>11}' for c in COLUMNS)
    header += f'{"floor fr":>10}{"floor tip":>10}{"2sd fr":>10}{"2sd tip":>9}'
    print('errors in mN (RMSE; "event peak" = largest tip error within 0.5 s after a reversal '
          'or stop); phases: tip RMSE per truth phase')
    print(header)
    ratios = []
    checks: list[Check] = []
    for name in names:
        path = Path(name[5:]) if name.startswith('demo:') else ROOT / 'bags' / name
        bag = read_bag(path)
        results = {}
        for label in ('paper', 'new', 'causal', 'values', 'vcausal'):
            result, fl = run_config(bag, configure(name, label))
            results[label] = (result, fl)
            print(row(name, label, result, fl), flush=True)
        live = recorded_estimates(path, bag['t_wrench'].size) if name.startswith('demo:') \
            else None
        if live is not None:
            print(row(name, 'live', score(bag, live), None,
                      '   (the estimates recorded in the run)'), flush=True)
        (paper, _), (new, fl_new), (causal, _) = (results[k] for k in ('paper', 'new', 'causal'))
        ratios.append(ratio_line(name, paper, [new, causal], fl_new))
        checks.append((name, paper, {'offline': new, 'live': causal}, fl_new))
    print('\nratios paper / new (offline, zero-lag) and paper / causal (the live velocity); '
          'new / floor (friction); paper / floor (friction: the ratio the same model reaches '
          'with the truth relative velocity)')
    print(ratio_header(['', ' live']))
    print('\n'.join(ratios))
    print_acceptance(checks, offline=True)
    return 0


#: The friction parameters a normal-load scale multiplies (``--friction-scale``).
LOAD_SCALED = ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'karnopp_coulomb', 'karnopp_viscous')
#: The torque evidence's memory [s] in the "torque" rows (``torque_memory``).
TORQUE_MEMORY = 20.0


def spin_main(names: list[str], scale: float = 1.0) -> int:
    """The spinning needle: the spin-aware friction against the spin-blind one, per phase.

    Each spin bag with the physical values (``bags/physical_porcine_tissue.yaml``, the defaults:
    the tissue bank), offline (zero-lag velocity) and causal (the live pipeline's velocity),
    once with ``needle_radius`` (spin-aware) and once with 0 (spin-blind, today's model); the
    floor is the spin-aware model driven by the truth relative velocity and spin. "torque": the
    spin-aware model with the torque channel's evidence about the friction scale
    (``torque_memory`` :data:`TORQUE_MEMORY`). ``scale``: the friction's normal load off by this
    factor (:data:`LOAD_SCALED` multiplied: a user's friction values that do not fit the tissue).
    """
    if scale != 1.0:
        print(f'the friction values x {scale:g} (the normal load off by that factor)')
    phases = ['tip cutting', 'tip sliding', 'tip retracting', 'tip stopped', 'tip all']
    print('spinning needle: errors in mN (RMSE); friction = axial friction; tip per truth phase '
          '(cutting = the tip cutting fresh tissue); torque = friction torque RMSE [uN m] '
          'against the truth, and torque.z measured against the truth (its noise)')
    print(f'{"bag":<32}{"velocity":<10}{"model":<8}{"friction":>10}'
          + ''.join(f'{p.replace("tip ", ""):>12}' for p in phases) + f'{"torque":>9}')
    for name in names:
        bag = read_bag(ROOT / 'bags' / name)
        rows = []
        for velocity in ('offline', 'causal'):
            base = configure(name, 'values' if velocity == 'offline' else 'vcausal')
            scaled = {key: getattr(base.friction, key) * scale for key in LOAD_SCALED}
            for label, radius, memory in (('aware', base.friction.needle_radius, 0.0),
                                          ('torque', base.friction.needle_radius, TORQUE_MEMORY),
                                          ('blind', 0.0, 0.0)):
                configs = base._replace(friction=dataclasses.replace(
                    base.friction, needle_radius=radius, torque_memory=memory, **scaled))
                est = offline.estimate(configs, bag['t_joint'], bag['q_joint'], bag['t_wrench'],
                                       bag['force_z'], rotation=bag['r_joint'],
                                       torque_z=bag['torque_z'])
                result = score(bag, est)
                torque = np.interp(bag['t_truth'], bag['t_joint'][est.joint_valid][
                    est.friction_valid], est.friction.friction_torque[est.friction_valid])
                result['torque'] = 1e3 * rms(torque - bag['friction_torque'])
                rows.append((velocity, label, result))
                if label == 'aware':
                    fl = floor(bag, configs, est)
                    fl['torque'] = 1e3 * rms(bag['torque_z'] - bag['friction_torque'])
                    rows.append((velocity, 'floor', fl))
        for velocity, label, result in rows:
            print(f'{name:<32}{velocity:<10}{label:<8}{result["friction"]:>10.1f}'
                  + ''.join(f'{result[p]:>12.1f}' for p in phases)
                  + f'{result["torque"]:>9.1f}', flush=True)
    return 0


def live_main(names: list[str]) -> int:
    """The live runs: needle_pipeline fed by bag_player, paper and new, floor beside each."""
    import tempfile

    sys.path.insert(0, str(ROOT / 'tests'))
    from ros_harness import RosContext, isolate_environment

    isolate_environment()
    header = f'{"bag":<28}{"config":<7}' + ''.join(f'{c.replace("tip ", ""):>11}' for c in COLUMNS)
    print('live: needle_pipeline (use_sim_time) fed by bag_player in real time; errors in mN as '
          'offline; "new" is the live (causal) configuration; floor as offline')
    print(header + f'{"floor fr":>10}{"floor tip":>10}   arrived')
    ratios = []
    checks: list[Check] = []
    with tempfile.TemporaryDirectory(prefix='accuracy-live-') as tmp, RosContext() as ros:
        probe = LiveProbe(ros, Path(tmp))
        for name in names:
            path = Path(name[5:]) if name.startswith('demo:') else ROOT / 'bags' / name
            bag = read_bag(path)
            results = {}
            for label, config in (('paper', 'paper'), ('new', 'causal'), ('values', 'vcausal')):
                configs = configure(name, config)
                _, fl = run_config(bag, configs)
                live, arrived = probe.run(path, configs, bag['t_wrench'])
                result = score(bag, live)
                results[label] = (result, fl)
                print(row(name, label, result, fl, f'   {arrived}'), flush=True)
            (paper, _), (new, fl_new) = results['paper'], results['new']
            ratios.append(ratio_line(name, paper, [new], fl_new))
            checks.append((name, paper, {'live': new}, fl_new))
    print('\nratios paper / new (live); new / floor (friction); paper / floor (friction)')
    print(ratio_header(['']))
    print('\n'.join(ratios))
    print_acceptance(checks, offline=False)
    return 0


if __name__ == '__main__':
    sys.exit(main())
