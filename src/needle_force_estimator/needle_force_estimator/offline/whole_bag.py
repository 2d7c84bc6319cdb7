"""Offline estimation over whole recordings: the nodes' cores applied to arrays (no rclpy).

:func:`estimate` runs observer -> friction -> cutting over joint and wrench arrays in stamp
order, with the batch kernels (the same compiled recurrences as the nodes' per-sample updates).
In the ``'detected'`` contact mode the friction's contact starts at the first puncture the
cutting stage detects. With the zero-lag velocity (offline has the future) the stages run twice
in batch: the puncture is found (from the interaction force, which no friction enters), then the
friction and the tip force run with the shaft in contact from the puncture itself
(:func:`puncture_stamp`). With the causal velocity (``--causal``: what the live pipeline computes)
the contact starts after the detecting sample, as live, and the mode runs sample by sample
through :class:`EstimatorPipeline`.
:func:`load_configs` reads the three configs from one ROS 2 parameter file, keyed by node name as
for the live nodes (or by ``needle_pipeline`` with ``observer.``/``friction.``/``cutting.``
prefixes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.param_files import stage_parameters

from ..core import cutting, cutting_batch, cutting_kernel, friction, friction_kernels, observer
from ..core.cutting_batch import CuttingSeries
from ..core.cutting_config import CuttingConfig, drop_saturated
from ..core.friction import ContactTracker
from ..core.friction_config import FrictionConfig, FrictionRun, tissue_candidates
from ..core.observer_config import ObserverConfig
from ..core.pipeline import STAGES, EstimatorPipeline, merge, share, stage_names
from ..core.tissue_bank import TissueBank, hypothesis_name, log_prior
from .tissue_search import HypothesisScorer, refine_state
from .torque_evidence import with_torque

#: metadata.yaml custom_data key: what the tissue bank found (no tissue state known), and on
#: what evidence.
TISSUE_CHOICE_KEY = 'needle_force_estimator.tissue_choice'

NODE_NAMES = {'observer': 'velocity_observer', 'friction': 'friction_estimator',
              'cutting': 'cutting_estimator'}


class Configs(NamedTuple):
    """The three stages' parameters."""

    observer: ObserverConfig
    friction: FrictionConfig
    cutting: CuttingConfig


def load_kernels() -> None:
    """Load every batch kernel the offline path runs (compile them on a fresh install).

    With the AOT extension this only runs each kernel once; on the JIT fallback the first call
    pays numba's start-up (docs/models.md, "Lab notes"), so the tools call this first and that
    start-up is a stage of its own in their summaries; tools/setup.sh calls it to fill the
    JIT's cache at build time.
    """
    friction_kernels.warm_up()
    observer.warm_up()
    cutting_kernel.warm_up()


def load_configs(path: str | Path | Sequence[str | Path] | None) -> Configs:
    """Read the three configs from ROS 2 parameter files, merged in order (defaults elsewhere).

    The set-up's facts are shared between the stages (:func:`.pipeline.share`).

    Raises:
        ConfigError: Unreadable file, no entry for any of the nodes, a misspelt section or a
            parameter no node declares (naming the closest name), two values of one fact, or
            invalid values.

    """
    return read_configs(path).configs


class ConfigsRead(NamedTuple):
    """The three configs and what the parameter files said (:func:`read_configs`).

    Attributes:
        configs: The configs.
        given: Stage -> the names given (by a file, or shared from a stage's given value).
        notes: What was derived from what was given (the contact mode), one line each.
        warnings: Values that mean together what the user may not expect, one line each.

    """

    configs: Configs
    given: dict[str, tuple[str, ...]]
    notes: list[str]
    warnings: list[str]


def read_configs(path: str | Path | Sequence[str | Path] | None) -> ConfigsRead:
    """:func:`load_configs` with the names given, the notes and the warnings.

    Raises:
        ConfigError: As :func:`load_configs`.

    """
    paths = [] if path is None else [path] if isinstance(path, (str, Path)) else list(path)
    shared = share(merge([stage_parameters([p], known=stage_names()) for p in paths]))
    configs = Configs(ObserverConfig.from_parameters(shared.values['observer']),
                      FrictionConfig.from_parameters(shared.values['friction']),
                      CuttingConfig.from_parameters(shared.values['cutting']))
    return ConfigsRead(configs, {stage: tuple(shared.values[stage]) for stage, _ in STAGES},
                       [line for _, line in shared.notes],
                       [line for _, line in shared.warnings])


class Estimates(NamedTuple):
    """Estimates for a recording.

    Attributes:
        joint_valid: Per joint sample: True where a velocity estimate was produced.
        velocity: Observer outputs (arrays over the accepted joint samples).
        friction_valid: Per accepted velocity sample: True where friction was produced.
        friction: Friction outputs over the accepted velocity samples.
        cutting: Cutting outputs, one row per wrench sample (``valid`` marks produced rows).
        entry_position: Detected tissue entry [m] (first puncture), or None.
        tissue_choice: With no tissue state known, what the tissue bank found and on what
            evidence ('' otherwise).

    """

    joint_valid: npt.NDArray[np.bool_]
    velocity: observer.ObserverRun
    friction_valid: npt.NDArray[np.bool_]
    friction: FrictionRun
    cutting: CuttingSeries
    entry_position: float | None
    tissue_choice: str = ''


def velocity_method(configs: Configs, zero_lag: bool | None = None) -> str:
    """The velocity an offline run uses, as a line for its output's metadata."""
    use = configs.observer.offline_velocity == 'zero_lag' if zero_lag is None else zero_lag
    if use:
        entry = ('; detected contact from the first puncture itself (non-causal)'
                 if configs.friction.contact_mode == 'detected' else '')
        return (f'zero_lag: forward-backward (non-causal) velocity and acceleration, '
                f'{configs.observer.zero_lag_cutoff:g} Hz zero-phase low-pass; slow velocity '
                f'from the causal observer{entry}')
    return 'causal: the live velocity observers (as the nodes)'


def estimate(configs: Configs, joint_stamps: npt.ArrayLike, joint_positions: npt.ArrayLike,
             wrench_stamps: npt.ArrayLike, force_z: npt.ArrayLike, *,
             progress: Callable[[int], None] | None = None,
             zero_lag: bool | None = None,
             rotation: npt.ArrayLike | None = None,
             torque_z: npt.ArrayLike | None = None) -> Estimates:
    """Run the three stages over a recording.

    The needle velocity is zero-lag (forward-backward, :func:`observer.zero_lag`) when
    ``zero_lag`` is True, or when it is None and the observer's ``offline_velocity`` is
    ``'zero_lag'`` (the default); otherwise the live observers' (causal, as the nodes). The
    zero-lag run uses the future in the ``'detected'`` contact mode too: the shaft is in
    contact from the first puncture itself, not from its detection (module docstring).

    Args:
        configs: Parameters.
        joint_stamps: Joint-state stamps [s], in order.
        joint_positions: The observed joint's positions (joint units).
        wrench_stamps: Wrench stamps [s], in order.
        force_z: ``force.z`` [N].
        progress: Called with the number of joint samples done (per-sample path only).
        zero_lag: Velocity choice (see above); None = the observer config's.
        rotation: ``needle_rotation`` [rad] of the same joint samples (NaN: absent; None: none).
        torque_z: ``torque.z`` [N m] per wrench sample: the friction's scale (None: unused).

    Returns:
        The estimates.

    """
    if torque_z is not None and configs.friction.uses_torque:  # (offline.torque_evidence)
        est = estimate(configs, joint_stamps, joint_positions, wrench_stamps, force_z,
                       progress=progress, zero_lag=zero_lag, rotation=rotation)
        ok = est.friction_valid
        return est._replace(cutting=with_torque(
            configs.friction, np.asarray(joint_stamps)[est.joint_valid][ok],
            est.friction.friction_torque[ok], wrench_stamps, torque_z, est.cutting))
    t_joint = np.asarray(joint_stamps, dtype=np.float64)
    q_joint = np.asarray(joint_positions, dtype=np.float64)
    r_joint = (np.full(t_joint.shape, np.nan) if rotation is None
               else np.asarray(rotation, dtype=np.float64))
    t_wrench = np.asarray(wrench_stamps, dtype=np.float64)
    f_wrench = drop_saturated(force_z, configs.cutting.force_range)
    use_zero_lag = configs.observer.offline_velocity == 'zero_lag' if zero_lag is None \
        else zero_lag
    if use_zero_lag:
        configs = configs._replace(friction=configs.friction.for_zero_lag())
    vel = (observer.zero_lag if use_zero_lag else observer.run)(t_joint, q_joint,
                                                                configs.observer)
    detected = configs.friction.contact_mode == 'detected'
    if detected and not use_zero_lag:
        return _estimate_per_sample(configs, t_joint, q_joint, t_wrench, f_wrench, progress,
                                    r_joint)
    if configs.friction.chooses_tissue:
        return _choose_tissue(configs, t_joint, q_joint, t_wrench, force_z, use_zero_lag,
                              r_joint)
    ok = vel.valid
    vel_ok = observer.ObserverRun(*(column[ok] for column in vel))  # type: ignore[arg-type]
    stamps = t_joint[ok]
    v_rel = vel_ok.velocity_slow if configs.friction.source == 'slow' \
        else vel_ok.velocity_fast
    tracker = ContactTracker(configs.friction)
    contact = tracker.contact_lengths(vel_ok.position)  # 'detected': none until the entry

    def stages(contact: FloatArray) -> tuple[FrictionRun, CuttingSeries,
                                             cutting.CuttingEstimator]:
        fr = friction.run(stamps, v_rel, contact, configs.friction, position=vel_ok.position,
                          rotation=r_joint[ok])
        f_ok = fr.valid
        core = cutting.CuttingEstimator(configs.cutting)
        estimates = cutting_batch.EstimateSeries(
            stamps[f_ok], vel_ok.position[f_ok], vel_ok.velocity_fast[f_ok],
            vel_ok.velocity_slow[f_ok], vel_ok.acceleration[f_ok], fr.force[f_ok],
            fr.contact_length[f_ok])
        cut = cutting_batch.run(configs.cutting, t_wrench, f_wrench, estimates, estimator=core)
        return fr, cut, core

    fr, cut, core = stages(contact)
    if detected and core.entry_detected_position is not None:
        # the puncture (found from the interaction force, which no friction enters) places
        # the entry; the friction and the tip force are run again with the contact from there
        tracker.set_entry(core.entry_detected_position)
        contact = tracker.contact_lengths(vel_ok.position)
        at = puncture_stamp(t_wrench, cut, configs.cutting.puncture_window)
        contact[:int(np.searchsorted(stamps, at))] = 0.0
        fr, cut, core = stages(contact)
    return Estimates(ok, vel_ok, fr.valid, fr, with_uncertainty(configs, t_wrench, cut),
                     core.entry_detected_position)


def with_uncertainty(configs: Configs, wrench_stamps: FloatArray, cut: CuttingSeries,
                     bank: TissueBank | None = None) -> CuttingSeries:
    """The cutting outputs of one model with their 1-sigma (a bank of that one hypothesis).

    ``bank``: the one to continue (a stream's); a new one when None.
    """
    bank = bank if bank is not None else TissueBank(configs.friction, configs.cutting, [])
    return bank.merge(cut, bank.run(wrench_stamps, cut, []))


def _choose_tissue(configs: Configs, t_joint: FloatArray, q_joint: FloatArray,
                   t_wrench: FloatArray, force_z: npt.ArrayLike, zero_lag: bool,
                   rotation: FloatArray) -> Estimates:
    """No tissue state known: the tissue bank.

    With the zero-lag velocity the hypothesis the whole recording's likelihood favours
    (:func:`search_tissue`); with the causal one a run with the papers' model and one with each
    live candidate (the rigid tissue's, the live tissue states), weighed per sample by the
    :class:`~..core.tissue_bank.TissueBank` as the live pipeline weighs them.
    """
    if zero_lag:
        found = search_tissue(configs, t_joint, q_joint, t_wrench, force_z,
                              rotation=rotation)[2]
        assert found is not None
        return found
    papers_configs, candidate_configs = choice_configs(configs)
    papers = estimate(papers_configs, t_joint, q_joint, t_wrench, force_z, zero_lag=zero_lag,
                      rotation=rotation)
    # (each candidate's velocity is the papers' run's: only its friction and cutting are kept)
    cuttings: list[CuttingSeries] = []
    frictions: list[FrictionRun] = []
    for candidate in candidate_configs:
        run = estimate(candidate, t_joint, q_joint, t_wrench, force_z, zero_lag=zero_lag,
                       rotation=rotation)
        cuttings.append(run.cutting)
        frictions.append(run.friction)
        del run
    bank = TissueBank(configs.friction, configs.cutting)
    weighed = bank.run(t_wrench, papers.cutting, cuttings)
    stamps = t_joint[papers.joint_valid]
    weights = friction_weights(t_wrench, weighed.weights, stamps, bank_prior(bank))
    return papers._replace(
        friction=weigh_friction(papers.friction, frictions, weights,
                                configs.friction.model_error_floor),
        cutting=bank.merge(papers.cutting, weighed),
        tissue_choice=causal_line(bank))


def bank_prior(bank: TissueBank) -> FloatArray:
    """The weights before any evidence (what a friction sample before every wrench takes)."""
    return np.exp(bank.log_prior)  # (the log prior is normalised)


def friction_weights(wrench_stamps: FloatArray, weights: FloatArray,
                     friction_stamps: FloatArray, before: FloatArray) -> FloatArray:
    """Per friction sample: the bank's weights after the last wrench sample stamped before it.

    (As the live pipeline publishes it: a friction sample goes out before the wrench samples
    its estimate completes.) ``weights``: hypotheses x wrench samples; ``before``: the weights
    carried in (a friction sample before every wrench sample of the piece takes them).
    """
    index = np.searchsorted(wrench_stamps, friction_stamps, side='left') - 1
    first = index < 0
    rows = weights[:, np.maximum(index, 0)] if weights.shape[1] else \
        np.repeat(before[:, None], index.size, axis=1)
    return np.where(first[None, :], before[:, None], rows)


def weigh_friction(papers: FrictionRun, candidates: Sequence[FrictionRun],
                   weights: FloatArray, floor: float) -> FrictionRun:
    """The friction outputs with the hypotheses' mean force under ``weights`` and its 1-sigma.

    ``weights``: hypotheses (the papers' first) x friction samples; where a hypothesis has no
    output the papers' stands. The other columns are the papers' model's.
    """
    forces = np.vstack([papers.force, *(c.force for c in candidates)])
    valid = papers.valid.copy()
    for c in candidates:
        valid &= c.valid
    safe = np.where(valid[None, :], forces, 0.0)
    mean = (weights * safe).sum(axis=0)
    spread = (weights * (safe - mean) ** 2).sum(axis=0)
    touching = (safe != 0.0).any(axis=0)
    std = np.sqrt(np.where(touching, spread + floor * floor, 0.0))
    torques = np.vstack([papers.friction_torque, *(c.friction_torque for c in candidates)])
    torque = (weights * np.where(valid[None, :], torques, 0.0)).sum(axis=0)
    return papers._replace(force=np.where(valid, mean, papers.force),
                           force_std=np.where(valid, std, papers.force_std),
                           friction_torque=np.where(valid, torque, papers.friction_torque))


def causal_line(bank: TissueBank) -> str:
    """What the causal tissue bank found, for the output's metadata."""
    return f'causal, per sample: the posterior mean of the tissue bank ({bank.summary()})'


def whole_recording_line(chosen: FrictionConfig | None, bank: TissueBank, scores: FloatArray,
                         hypotheses: int) -> str:
    """The zero-lag bank's finding for the metadata (``chosen`` None: the papers' model).

    ``scores``: its and the papers' log posterior (by ``bank``), of ``hypotheses`` tried.
    """
    return (f'whole recording: {hypothesis_name(chosen)}, the most likely of '
            f"{hypotheses} tissue hypotheses (log posterior {scores[1]:.1f}, the papers' model "
            f'{scores[0]:.1f}; {bank.evidence_line()})')


def choice_configs(configs: Configs) -> tuple[Configs, list[Configs]]:
    """The tissue bank's models: the papers', and each live candidate."""
    return (configs._replace(friction=replace(configs.friction, tissue_search='none')),
            [configs._replace(friction=c)
             for c in tissue_candidates(configs.friction, live=True)])


#: The search's rounds before the full rate: the joint rates [Hz] the hypotheses run at (every
#: k-th joint sample, all the wrench samples) and how many of the most likely go on to the next
#: round (the rigid tissue's always); the refinement runs at the last rate.
SEARCH_RATES = (62.5, 250.0)
SEARCH_KEPT = (12, 4)


def search_strides(joint_stamps: FloatArray) -> list[int]:
    """Every-k-th joint sample of each round of :data:`SEARCH_RATES` (1: the full rate)."""
    period = float(np.median(np.diff(joint_stamps))) if joint_stamps.size > 1 else 0.0
    return [max(1, int(round(1.0 / (rate * period)))) if period > 0.0 else 1
            for rate in SEARCH_RATES]


def search_tissue(configs: Configs, t_joint: FloatArray, q_joint: FloatArray,
                  t_wrench: FloatArray, force_z: npt.ArrayLike, *, keep: bool = True,
                  progress: Callable[[int, int], None] | None = None,
                  rotation: FloatArray | None = None
                  ) -> tuple[Configs, str, Estimates | None]:
    """The zero-lag tissue bank: the hypothesis the whole recording's likelihood favours.

    Each candidate (:func:`tissue_candidates`) runs over the recording with the zero-lag
    velocity, and the :class:`~..core.tissue_bank.TissueBank`'s summed log-likelihood (no
    forgetting) plus its log prior scores it against the papers' model
    (:class:`~.tissue_search.HypothesisScorer`): first on thinned joint samples, the most likely
    of each round and the rigid tissue's going on to the next and at last to all of them
    (:data:`SEARCH_RATES`, :data:`SEARCH_KEPT`); a tissue state is then refined between the
    grid points (:func:`~.tissue_search.refine_state`). The most likely hypothesis serves the whole
    recording. ``progress(done, total)`` after each round.

    Returns:
        The configuration taken, the finding in a line (for the metadata), and its estimates
        (the line in :attr:`Estimates.tissue_choice`; None unless ``keep``).

    """
    configs = configs._replace(friction=configs.friction.for_zero_lag())  # (as estimate's)
    papers_configs = choice_configs(configs)[0]
    papers_run = estimate(papers_configs, t_joint, q_joint, t_wrench, force_z, zero_lag=True,
                          rotation=rotation)
    ok = papers_run.friction_valid
    velocity = observer.ObserverRun(*(c[ok] for c in papers_run.velocity))  # type: ignore
    r_joint = np.full(t_joint.shape, np.nan) if rotation is None else rotation
    scorer = HypothesisScorer(configs.friction, configs.cutting,
                              t_joint[papers_run.joint_valid][ok], velocity,
                              papers_run.friction.contact_length[ok],
                              r_joint[papers_run.joint_valid][ok], t_wrench, papers_run.cutting)
    candidates = tissue_candidates(configs.friction)
    prior = log_prior(candidates)
    rounds = 4
    if progress is not None:
        progress(1, rounds)
    verified = list(range(len(candidates)))
    strides = search_strides(t_joint[papers_run.joint_valid][ok])
    for stride, kept in zip(strides, SEARCH_KEPT, strict=True):
        if len(verified) > kept + 1:
            ranked = scorer.scores([candidates[k] for k in verified], prior[1:][verified],
                                   stride)[0]
            verified = sorted({0, *(verified[i] for i in
                                    np.argsort(-ranked, kind='stable')[:kept].tolist())})
    if progress is not None:
        progress(2, rounds)
    scores, banks = scorer.scores([candidates[k] for k in verified],
                                  prior[1:][verified], 1)
    best = int(np.argmax(scores))
    score, chosen, bank = float(scores[best]), candidates[verified[best]], banks[best]
    papers_score = scorer.papers_score
    if progress is not None:
        progress(3, rounds)
    if chosen.has_tissue_state:  # a tissue state: refined between the grid points
        refined = refine_state(scorer, chosen, prior[verified[best] + 1], strides[-1])
        if refined is not None and refined[0] > score:
            score, chosen, bank = refined
    if progress is not None:
        progress(4, rounds)
    taken = score > papers_score
    line = whole_recording_line(chosen if taken else None, bank,
                                np.array([papers_score, score]), len(candidates) + 1)
    found = configs._replace(friction=chosen if taken else papers_configs.friction)
    estimates = None
    if keep:
        estimates = (estimate(found, t_joint, q_joint, t_wrench, force_z, zero_lag=True,
                              rotation=rotation) if taken else papers_run)
    return found, line, None if estimates is None else estimates._replace(tissue_choice=line)


def puncture_stamp(wrench_stamps: FloatArray, cut: CuttingSeries, window: float) -> float:
    """Stamp [s] of the first puncture itself, from a run that detected it.

    The detector declares a puncture once the smoothed interaction force has dropped enough
    below its maximum of the last ``window`` seconds (``puncture_window``): up to that long
    after the rupture. The rupture is a step in the interaction force, down (the tip load
    lets go) or up (the pressed-down surface springs back along the shaft and drags it): the
    puncture is the sample after the largest one-sample change within ``window`` up to the
    detecting sample. Offline the future is known, so the shaft contact starts there instead
    of after the detection as live.

    Args:
        wrench_stamps: The wrench stamps of ``cut`` [s].
        cut: Cutting outputs with a puncture counted.
        window: ``puncture_window`` [s].

    """
    counted = np.flatnonzero(cut.valid & (cut.puncture_count > 0))
    detected_at = wrench_stamps[counted[0]]
    near = np.flatnonzero(cut.valid & (wrench_stamps >= detected_at - window)
                          & (wrench_stamps <= detected_at))
    if near.size < 2:
        return float(detected_at)
    step = np.abs(np.diff(cut.interaction_force[near]))
    return float(wrench_stamps[near[int(np.argmax(step)) + 1]])


def _estimate_per_sample(configs: Configs, t_joint: FloatArray, q_joint: FloatArray,
                         t_wrench: FloatArray, f_wrench: FloatArray,
                         progress: Callable[[int], None] | None,
                         r_joint: FloatArray) -> Estimates:
    """The causal ``'detected'`` contact mode: the live pipeline, sample by sample in order."""
    pipe = EstimatorPipeline(*configs)
    n, m = t_joint.shape[0], t_wrench.shape[0]
    joint_valid = np.zeros(n, dtype=bool)
    vel_rows: list[tuple[float, ...]] = []
    fr_rows: list[tuple[float, ...]] = []
    fr_valid: list[bool] = []
    cut_rows: dict[int, tuple[object, ...]] = {}
    wrench_index = 0

    def take(results: list) -> None:
        for result in results:
            if result.output is not None:
                cut_rows[result.token] = (*result.output, int(result.status))

    max_wait = configs.cutting.max_wait
    tolerance = configs.cutting.stamp_tolerance
    for i in range(n):
        velocity, fric = pipe.on_joint(float(t_joint[i]), float(q_joint[i]), float(r_joint[i]))
        if velocity is not None:
            joint_valid[i] = True
            vel_rows.append(tuple(velocity))
            fr_valid.append(fric is not None)
            fr_rows.append(tuple(fric) + (False, True) if fric is not None
                           else (np.nan,) * 8 + (False, False))
        # As the live cutting_estimator with no latency: a wrench sample goes out as soon as an
        # estimate at or after its stamp is in, or once its wait ran out before the next one.
        # Its puncture (and so the friction's detected entry) then counts from the next joint
        # sample on, as in the live run; waiting for the deadline instead delayed the entry.
        ready = t_joint[i] + tolerance if fric is not None else -np.inf
        horizon = t_joint[i + 1] if i + 1 < n else np.inf
        while wrench_index < m and (t_wrench[wrench_index] <= ready
                                    or t_wrench[wrench_index] + max_wait < horizon):
            take(pipe.on_wrench(float(t_wrench[wrench_index]), float(f_wrench[wrench_index]),
                                wrench_index, None))
            wrench_index += 1
        if progress is not None and i % 10000 == 0:
            progress(i)
    while wrench_index < m:
        take(pipe.on_wrench(float(t_wrench[wrench_index]), float(f_wrench[wrench_index]),
                            wrench_index, None))
        wrench_index += 1
    take(pipe.cutting.process(None))
    vel_cols = np.array(vel_rows, dtype=np.float64).reshape(-1, 5)
    velocity_run = observer.ObserverRun(vel_cols[:, 0], vel_cols[:, 1], vel_cols[:, 2],
                                    vel_cols[:, 3], vel_cols[:, 4].astype(bool),
                                    np.ones(vel_cols.shape[0], dtype=bool))
    fr_cols = np.array(fr_rows, dtype=np.float64).reshape(-1, 10)
    fr = FrictionRun(fr_cols[:, 0], fr_cols[:, 1], fr_cols[:, 2], fr_cols[:, 3],
                     fr_cols[:, 4], fr_cols[:, 8].astype(bool), fr_cols[:, 9].astype(bool),
                     fr_cols[:, 5], fr_cols[:, 6], fr_cols[:, 7])
    return Estimates(joint_valid, velocity_run, np.array(fr_valid, dtype=bool), fr,
                     _series(cut_rows, m), pipe.cutting.estimator.entry_detected_position)


def _series(rows: dict[int, tuple[object, ...]], m: int) -> CuttingSeries:
    """Cutting rows (by wrench index) -> a CuttingSeries with NaN where nothing was produced."""
    floats = np.full((m, 9), np.nan)
    phase = np.zeros(m, dtype=np.uint8)
    punct = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.uint32)
    stale = np.zeros(m, dtype=bool)
    status = np.zeros(m, dtype=np.uint8)
    valid = np.zeros(m, dtype=bool)
    for j, row in rows.items():
        (cut_f, inter, inert, fric, ph, depth, maxd, pd, pc, age, st, f_std, c_std, stat) = row
        floats[j] = (cut_f, inter, inert, fric, depth, maxd, age, f_std, c_std)
        phase[j], count[j], status[j] = int(ph), int(pc), int(stat)  # type: ignore[call-overload]
        punct[j], stale[j], valid[j] = bool(pd), bool(st), True
    return CuttingSeries(floats[:, 0], floats[:, 1], floats[:, 2], floats[:, 3], phase,
                         floats[:, 4], floats[:, 5], punct, count, floats[:, 6], stale, status,
                         valid, floats[:, 7], floats[:, 8])
