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
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.param_files import stage_parameters

from ..core import cutting, cutting_batch, cutting_kernel, friction, friction_kernels, observer
from ..core.cutting_batch import CuttingSeries
from ..core.cutting_config import CuttingConfig, drop_saturated
from ..core.friction import ContactTracker
from ..core.friction_config import (
    SEARCH_PARSIMONY,
    FrictionConfig,
    FrictionRun,
    tissue_candidates,
    tissue_name,
)
from ..core.observer_config import ObserverConfig
from ..core.pipeline import EstimatorPipeline
from ..core.shared_facts import STAGES, merge, share, stage_names
from ..core.tissue_choice import AVERAGE, TissueChoice, mean_friction

#: metadata.yaml custom_data key: which friction model the tissue choice took (no tissue state
#: known), and on what evidence.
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

    With the AOT extension (:mod:`.aot`, built by tools/setup.sh beside the installed modules)
    the kernels are in memory once their modules are imported and this only runs them once
    (well under a millisecond); numba is never imported. On the JIT fallback (no extension, or
    a stale one: :data:`.jit.BACKEND` ``'jit'``) the first numba kernel call of a process pays
    numba's own start-up (its type registries, llvmlite, scipy's BLAS: ~0.3 s quiet, over 1 s
    loaded) even when the compiled code comes from the cache; the tools call this first so
    whatever start-up there is is a stage of its own in their summaries, and tools/setup.sh
    calls it (on the JIT) to fill the JIT's cache at build time.
    """
    friction_kernels.warm_up()
    observer.warm_up()
    cutting_kernel.warm_up()


def load_configs(path: str | Path | Sequence[str | Path] | None) -> Configs:
    """Read the three configs from ROS 2 parameter files, merged in order (defaults elsewhere).

    The set-up's facts are shared between the stages (:func:`.shared_facts.share`).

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
        tissue_choice: With no tissue state known, which friction model the tissue choice
            took and on what evidence ('' otherwise).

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
             zero_lag: bool | None = None) -> Estimates:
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

    Returns:
        The estimates.

    """
    t_joint = np.asarray(joint_stamps, dtype=np.float64)
    q_joint = np.asarray(joint_positions, dtype=np.float64)
    t_wrench = np.asarray(wrench_stamps, dtype=np.float64)
    f_wrench = drop_saturated(force_z, configs.cutting.force_range)
    use_zero_lag = configs.observer.offline_velocity == 'zero_lag' if zero_lag is None \
        else zero_lag
    vel = (observer.zero_lag if use_zero_lag else observer.run)(t_joint, q_joint,
                                                                configs.observer)
    detected = configs.friction.contact_mode == 'detected'
    if detected and not use_zero_lag:
        return _estimate_per_sample(configs, t_joint, q_joint, t_wrench, f_wrench, progress)
    if configs.friction.chooses_tissue:
        return _choose_tissue(configs, t_joint, q_joint, t_wrench, force_z, use_zero_lag)
    ok = vel.valid
    vel_ok = observer.ObserverRun(*(column[ok] for column in vel))  # type: ignore[arg-type]
    stamps = t_joint[ok]
    v_rel = vel_ok.velocity_slow if configs.friction.source == 'slow' \
        else vel_ok.velocity_fast
    tracker = ContactTracker(configs.friction)
    contact = tracker.contact_lengths(vel_ok.position)  # 'detected': none until the entry

    def stages(contact: FloatArray) -> tuple[FrictionRun, CuttingSeries,
                                             cutting.CuttingEstimator]:
        fr = friction.run(stamps, v_rel, contact, configs.friction, position=vel_ok.position)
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
    return Estimates(ok, vel_ok, fr.valid, fr, cut, core.entry_detected_position)


def _choose_tissue(configs: Configs, t_joint: FloatArray, q_joint: FloatArray,
                   t_wrench: FloatArray, force_z: npt.ArrayLike, zero_lag: bool) -> Estimates:
    """No tissue state known: the tissue choice.

    With the zero-lag velocity the model the whole recording's evidence fits best
    (:func:`search_tissue`); with the causal one a run with the papers' model and one with each
    live candidate (the rigid tissue's, the live tissue states), merged per sample by the
    :class:`~..core.tissue_choice.TissueChoice` as the live pipeline makes it.
    """
    if zero_lag:
        found = search_tissue(configs, t_joint, q_joint, t_wrench, force_z)[2]
        assert found is not None
        return found
    papers_configs, candidate_configs = choice_configs(configs)
    papers = estimate(papers_configs, t_joint, q_joint, t_wrench, force_z, zero_lag=zero_lag)
    # (each candidate's velocity is the papers' run's: only its friction and cutting are kept)
    cuttings: list[CuttingSeries] = []
    frictions: list[FrictionRun] = []
    for candidate in candidate_configs:
        run = estimate(candidate, t_joint, q_joint, t_wrench, force_z, zero_lag=zero_lag)
        cuttings.append(run.cutting)
        frictions.append(run.friction)
        del run
    choice = TissueChoice(configs.friction, configs.cutting)
    chosen = choice.choose(papers.cutting, cuttings)
    stamps = t_joint[papers.joint_valid]
    return papers._replace(
        friction=merge_friction(papers.friction, frictions,
                                *friction_choice(t_wrench, chosen, stamps, choice.averaged)),
        cutting=merge_choice(papers.cutting, cuttings, chosen, choice.averaged),
        tissue_choice=causal_line(float(np.mean(chosen >= 0)) if chosen.size else 0.0,
                                  choice))


def merge_choice(papers: CuttingSeries, candidates: Sequence[CuttingSeries],
                 chosen: npt.NDArray[np.int64],
                 weights: FloatArray | None = None) -> CuttingSeries:
    """The cutting outputs of the chosen model per wrench sample (-1: the papers').

    Where the mean serves (:data:`~..core.tissue_choice.AVERAGE`; ``weights``: the models'
    weights per sample, :attr:`TissueChoice.averaged`) the friction is the models' mean and
    the tip force the interaction force less it; the rest is the papers'.
    """
    columns: list[Any] = []
    for j, column in enumerate(papers):
        merged = np.asarray(column)
        for i, candidate in enumerate(candidates):
            merged = np.where(chosen == i, np.asarray(candidate[j]), merged)
        columns.append(merged)
    series = CuttingSeries(*columns)
    average = chosen == AVERAGE
    friction_force = _with_mean(series.friction_force, average, weights,
                                papers.friction_force, [c.friction_force for c in candidates])
    return series._replace(friction_force=friction_force, cutting_force=np.where(
        average, series.interaction_force - friction_force, series.cutting_force))


def _with_mean(column: FloatArray, average: npt.NDArray[np.bool_], weights: FloatArray | None,
               papers: FloatArray, candidates: Sequence[FloatArray]) -> FloatArray:
    """``column`` with the models' mean (:func:`mean_friction`) at the rows ``average``."""
    if not average.any():
        return column
    if weights is None:
        raise ValueError('the mean serves at some samples, but no weights were given')
    out = column.copy()
    out[average] = mean_friction(weights[:, average], papers[average],
                                 [c[average] for c in candidates])
    return out


def friction_choice(wrench_stamps: FloatArray, chosen: npt.NDArray[np.int64],
                    friction_stamps: FloatArray, weights: FloatArray | None = None,
                    before: tuple[int, FloatArray | None] = (0, None)
                    ) -> tuple[npt.NDArray[np.int64], FloatArray | None]:
    """Per friction sample: the choice after the last wrench sample stamped before it.

    (As the live pipeline publishes it: a friction sample goes out before the wrench samples
    its estimate completes.) With the choice's weights per wrench sample (``weights``, for
    the mean) also theirs per friction sample. ``before``: the choice and its weights carried
    in from earlier pieces (at the start, the rigid tissue's: candidate 0).
    """
    index = np.searchsorted(wrench_stamps, friction_stamps, side='left') - 1
    first = index < 0
    at = np.maximum(index, 0)
    out = np.where(first, before[0], chosen[at] if chosen.size else before[0])
    carried = before[1]
    if not (out == AVERAGE).any():
        return out, None
    if weights is None or not chosen.size:  # (the mean only where it was carried in)
        assert carried is not None, 'the mean carried in without its weights'
        return out, np.repeat(carried[:, None], out.size, axis=1)
    rows = weights[:, at]
    return out, rows if carried is None else np.where(first, carried[:, None], rows)


def merge_friction(papers: FrictionRun, candidates: Sequence[FrictionRun],
                   chosen: npt.NDArray[np.int64],
                   weights: FloatArray | None = None) -> FrictionRun:
    """The friction outputs of the chosen model per sample (where both produced one).

    Where the mean serves (``weights`` as :func:`friction_choice` gives them) the force is
    the models' mean; the rest is the papers'.
    """
    columns: list[Any] = []
    for j, column in enumerate(papers):
        merged = column
        if column.dtype != np.bool_:
            for i, candidate in enumerate(candidates):
                merged = np.where((chosen == i) & papers.valid & candidate.valid,
                                  candidate[j], merged)
        columns.append(merged)
    run = FrictionRun(*columns)
    average = (chosen == AVERAGE) & papers.valid
    for candidate in candidates:
        average &= candidate.valid
    return run._replace(force=_with_mean(run.force, average, weights, papers.force,
                                         [c.force for c in candidates]))


def causal_line(share: float, choice: TissueChoice) -> str:
    """What the causal tissue choice took, for the output's metadata."""
    at_end = choice.serving
    return (f"causal, per sample: the suite's models on {share:.0%} of the wrench samples, "
            f'at the end {at_end} ({choice.summary()})')


def whole_recording_line(chosen: FrictionConfig | None, choice: TissueChoice) -> str:
    """What the tissue choice took for a whole recording, for the output's metadata.

    ``chosen``: the candidate taken (None: the papers' model); ``choice``: the evidence of the
    best candidate against the papers' model.
    """
    model = "the papers' model" if chosen is None else tissue_name(chosen)
    return f'whole recording: {model} ({choice.summary("the best candidate")})'


def choice_configs(configs: Configs) -> tuple[Configs, list[Configs]]:
    """The models of the causal tissue choice: the papers', and each live candidate."""
    return (configs._replace(friction=replace(configs.friction, still_tissue_samples=0)),
            [configs._replace(friction=c)
             for c in tissue_candidates(configs.friction, live=True)])


#: The search's first round runs every candidate on every SEARCH_STRIDE-th joint sample (the
#: wrench samples all: the evidence is theirs); the SEARCH_VERIFIED best of it and the rigid
#: tissue's run again on every joint sample, and that second round chooses. (A stride of 4 or
#: 5 picked the same model as the full rate on every reference bag, 10 not on two.)
SEARCH_STRIDE = 4
SEARCH_VERIFIED = 4


def search_tissue(configs: Configs, t_joint: FloatArray, q_joint: FloatArray,
                  t_wrench: FloatArray, force_z: npt.ArrayLike, *, keep: bool = True,
                  progress: Callable[[int, int], None] | None = None
                  ) -> tuple[Configs, str, Estimates | None]:
    """The zero-lag tissue choice: the model the whole recording's evidence fits best.

    Each candidate (:func:`tissue_candidates`) runs over the recording with the zero-lag
    velocity and is scored against the papers' model by a
    :class:`~..core.tissue_choice.TissueChoice` (its tip force where the tip is free, its
    excess over the tip's bounds behind the deepest point): first on thinned joint samples,
    then the best of those and the rigid tissue's on all of them (:data:`SEARCH_STRIDE`,
    :data:`SEARCH_VERIFIED`). The candidate with the smallest sum of squares is taken if it
    passes :attr:`~..core.tissue_choice.TissueChoice.whole_recording` (enough samples, below
    ``still_tissue_ratio`` of the papers'), the rigid tissue's unless a tissue state fits
    better by :data:`SEARCH_PARSIMONY`; else the papers' model. ``progress(done, total)``
    after each run.

    Returns:
        The configuration taken, the choice in a line (for the metadata), and its estimates
        (the line in :attr:`Estimates.tissue_choice`; None unless ``keep``: then one
        candidate's estimates at a time are in memory, not also the best one's).

    """
    papers_configs = choice_configs(configs)[0]
    papers_run = estimate(papers_configs, t_joint, q_joint, t_wrench, force_z, zero_lag=True)
    papers = papers_run.cutting
    papers_kept = papers_run if keep else None
    del papers_run
    candidates = tissue_candidates(configs.friction)
    thinned = len(candidates) > SEARCH_VERIFIED + 1
    # (runs: every candidate thinned, then at most the verified ones and the rigid tissue's)
    total = len(candidates) + (SEARCH_VERIFIED + 1 if thinned else 0)
    done = 0

    def scored(index: int, stride: int) -> tuple[float, TissueChoice, Estimates]:
        nonlocal done
        run = estimate(configs._replace(friction=candidates[index]), t_joint[::stride],
                       q_joint[::stride], t_wrench, force_z, zero_lag=True)
        choice = TissueChoice(configs.friction, configs.cutting, [candidates[index]])
        choice.score(papers, [run.cutting])
        done += 1
        if progress is not None:
            progress(done, total)
        # (the rigid tissue's is candidate 0: a tissue state must beat it by the parsimony)
        return float(choice.squares[0]) * (SEARCH_PARSIMONY if index == 0 else 1.0), choice, run

    verified = list(range(len(candidates)))
    if thinned:
        first = sorted((scored(k, SEARCH_STRIDE)[0], k) for k in range(len(candidates)))
        verified = sorted({0, *(k for _, k in first[:SEARCH_VERIFIED])})
        total = len(candidates) + len(verified)
    best: tuple[float, int, Estimates | None, TissueChoice] | None = None
    for k in verified:
        score, choice, run = scored(k, 1)
        if best is None or score < best[0]:
            best = (score, k, run if keep else None, choice)
        del run
    assert best is not None  # (the rigid tissue's is always a candidate)
    _, k, found, choice = best
    taken = choice.whole_recording
    line = whole_recording_line(candidates[k] if taken else None, choice)
    estimates = found if taken else papers_kept
    return (configs._replace(friction=candidates[k] if taken else papers_configs.friction),
            line, None if estimates is None else estimates._replace(tissue_choice=line))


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
                         progress: Callable[[int], None] | None) -> Estimates:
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
        velocity, fric = pipe.on_joint(float(t_joint[i]), float(q_joint[i]))
        if velocity is not None:
            joint_valid[i] = True
            vel_rows.append(tuple(velocity))
            fr_valid.append(fric is not None)
            fr_rows.append(tuple(fric) + (False, True) if fric is not None
                           else (np.nan,) * 5 + (False, False))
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
    fr_cols = np.array(fr_rows, dtype=np.float64).reshape(-1, 7)
    fr = FrictionRun(fr_cols[:, 0], fr_cols[:, 1], fr_cols[:, 2], fr_cols[:, 3],
                              fr_cols[:, 4], fr_cols[:, 5].astype(bool),
                              fr_cols[:, 6].astype(bool))
    return Estimates(joint_valid, velocity_run, np.array(fr_valid, dtype=bool), fr,
                     _series(cut_rows, m), pipe.cutting.estimator.entry_detected_position)


def _series(rows: dict[int, tuple[object, ...]], m: int) -> CuttingSeries:
    """Cutting rows (by wrench index) -> a CuttingSeries with NaN where nothing was produced."""
    floats = np.full((m, 8), np.nan)
    phase = np.zeros(m, dtype=np.uint8)
    punct = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.uint32)
    stale = np.zeros(m, dtype=bool)
    status = np.zeros(m, dtype=np.uint8)
    valid = np.zeros(m, dtype=bool)
    for j, row in rows.items():
        (cut_f, inter, inert, fric, ph, depth, maxd, pd, pc, age, st, stat) = row
        floats[j] = (cut_f, inter, inert, fric, depth, maxd, age, 0.0)
        phase[j], count[j], status[j] = int(ph), int(pc), int(stat)  # type: ignore[call-overload]
        punct[j], stale[j], valid[j] = bool(pd), bool(st), True
    return CuttingSeries(floats[:, 0], floats[:, 1], floats[:, 2], floats[:, 3], phase,
                         floats[:, 4], floats[:, 5], punct, count, floats[:, 6], stale, status,
                         valid)
