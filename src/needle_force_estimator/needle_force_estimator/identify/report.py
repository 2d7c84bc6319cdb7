"""Parameter file and report of ``identify`` (pure: yaml, numpy, matplotlib with the Agg backend).

The fitted parameter file is the BASE document with the fitted values under the nodes' own keys:

- ``/**/friction_estimator``: the primary model (the first fitted) and its parameters;
- ``/**/velocity_observer``: ``slow_gains = [a1s, a1s^2/4]`` when a1s was identified;
- ``/**/friction_estimator_<model>`` (e.g. ``friction_estimator_model_ii``): one complete
  friction_estimator parameter set per fitted model, for a node started under that name
  (``--ros-args -r __node:=friction_estimator_model_ii``); other nodes ignore these entries;
- ``/**/needle_pipeline``: the same values with the ``observer.``/``friction.``/``cutting.``
  prefixes, so the file also loads unchanged into ``needle_pipeline``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from needle_common.arrays import FloatArray
from needle_common.param_files import PIPELINE_PREFIXES

from .recording import RmseRow

#: Units and paper-style scale of each fitted parameter for the tables.
PARAMETER_UNITS: dict[str, str] = {
    'sigma0': 'N/m', 'sigma1': 'N s/m', 'sigma2': 'N s/m', 'mu_s': 'N', 'mu_c': 'N',
    'alpha': 's/m', 'lambda': '-', 'karnopp_coulomb': 'N', 'karnopp_viscous': 'N s/m',
    'tissue_stiffness': 'N/m', 'tissue_damping': 'N s/m',
}
NODE_FRICTION = 'friction_estimator'
NODE_OBSERVER = 'velocity_observer'


def model_node_name(model: str) -> str:
    """Node name of a model's own section, e.g. ``friction_estimator_model_iii_b``."""
    if model == 'karnopp':
        return f'{NODE_FRICTION}_karnopp'
    return f'{NODE_FRICTION}_model_' + model.lower().replace('-', '_')


def node_key(document: Mapping[str, Any], node: str) -> str | None:
    """The document's key for a node (``node``, ``/node``, ``/**/node``, ``/ns/node``)."""
    for key in document:
        name = str(key).strip()
        if name not in ('/**', '**') and name.strip('/').rsplit('/', 1)[-1] == node:
            return str(key)
    return None


def _section(document: dict[str, Any], node: str) -> dict[str, Any]:
    key = node_key(document, node)
    if key is None:
        key = f'/**/{node}'
        document[key] = {'ros__parameters': {}}
    entry = document[key]
    params = entry.setdefault('ros__parameters', {})
    assert isinstance(params, dict)
    return params


def _plain(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    return value


def fitted_document(base: Mapping[str, Any], model_parameters: Mapping[str, Mapping[str, Any]],
                    primary: str, slow_gains: Sequence[float] | None) -> dict[str, Any]:
    """BASE plus the fitted values (see the module docstring).

    Args:
        base: The BASE parameter document (as read by yaml).
        model_parameters: model -> complete friction_estimator parameters of that model.
        primary: The model the nodes' own ``friction_estimator`` section gets.
        slow_gains: ``[a1s, a2s]`` to write, or None to keep BASE's.

    """
    document: dict[str, Any] = yaml.safe_load(yaml.safe_dump(dict(base)))  # deep copy
    _section(document, NODE_FRICTION).update(_plain(dict(model_parameters[primary])))
    if slow_gains is not None:
        _section(document, NODE_OBSERVER)['slow_gains'] = _plain(list(slow_gains))
    for model, values in model_parameters.items():
        document[f'/**/{model_node_name(model)}'] = {'ros__parameters': _plain(dict(values))}
    pipeline: dict[str, Any] = {}
    for node, prefix in PIPELINE_PREFIXES.items():
        key = node_key(document, node)
        if key is None:
            continue
        for name, value in document[key].get('ros__parameters', {}).items():
            pipeline[name if name.startswith('qos_overrides') else f'{prefix}.{name}'] = value
    pipeline_section = _section(document, 'needle_pipeline')
    pipeline_section.update(pipeline)
    return document


class _Dumper(yaml.SafeDumper):
    """A safe dumper without anchors (a shared list must not become ``&id001``)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def write_document(document: Mapping[str, Any], path: Path, header: str) -> None:
    """Write a parameter document with a comment header."""
    comment = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
    text = yaml.dump(dict(document), Dumper=_Dumper, sort_keys=False)
    path.write_text(comment + text, encoding='utf-8')


# ------------------------------------------------------------------------------ tables


def _fmt(value: float, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return '-'
    return f'{value:.{digits}g}'


def parameter_table(model: str, names: Sequence[str], pooled: Mapping[str, float],
                    cycles: Sequence[Mapping[str, float]]) -> str:
    """Markdown table: parameter, unit, pooled fit, per-cycle mean +- std (002 Tables 2-4)."""
    lines = [f'| {model} | unit | pooled fit | per cycle: mean +- std (n = {len(cycles)}) |',
             '|---|---|---|---|']
    for name in names:
        values = np.array([c[name] for c in cycles], dtype=float)
        if values.size:
            spread = f'{_fmt(float(values.mean()))} +- ' + (
                _fmt(float(values.std(ddof=1))) if values.size > 1 else '-')
        else:
            spread = '-'
        lines.append(f'| {name} | {PARAMETER_UNITS.get(name, "")} | {_fmt(pooled[name])} | '
                     f'{spread} |')
    return '\n'.join(lines)


def determination_table(model: str, fit: Any) -> str:
    """Markdown table: how well the data determine each fitted parameter of a pooled fit.

    ``fit`` is an :class:`~needle_force_estimator.identification.Fit`: the near-optimal starts'
    range, the strongest correlation at the optimum, and whether the parameter is left open.
    """
    lines = [f'| {model} | unit | near-optimal starts: lowest .. highest | strongest correlation '
             '| determined |', '|---|---|---|---|---|']
    for name, (low, high) in fit.spread.items():
        other = fit.correlation.get(name)
        corr = f'{other[1]:+.3f} with {other[0]}' if other else '- (at a bound)'
        verdict = ('yes' if name not in fit.undetermined else
                   '**no** (at a bound)' if not other and len(fit.correlation) else '**no**')
        lines.append(f'| {name} | {PARAMETER_UNITS.get(name, "")} | {_fmt(low)} .. '
                     f'{_fmt(high)} | {corr} | {verdict} |')
    return '\n'.join(lines)


def rmse_table(rows: Mapping[str, Mapping[str, RmseRow]], columns: Sequence[str]) -> str:
    """002 Table 5's form [mN]: Total / Low range / High range blocks, one row per model."""
    lines = ['| range | model | ' + ' | '.join(columns) + ' |',
             '|---|---|' + '---|' * len(columns)]
    for label, attr in (('Total', 'total'), ('Low range', 'low'), ('High range', 'high')):
        for model, per in rows.items():
            cells = [_fmt(1e3 * getattr(per[c], attr), 3) if c in per else '-' for c in columns]
            lines.append(f'| {label} | {model} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def prediction_table(rows: Mapping[str, Mapping[str, RmseRow]], columns: Sequence[str]) -> str:
    """002 Table 6's form [mN]: one row per model, one column per bag (total RMSE)."""
    lines = ['| model | ' + ' | '.join(columns) + ' |', '|---|' + '---|' * len(columns)]
    for model, per in rows.items():
        lines.append(f'| {model} | ' + ' | '.join(
            _fmt(1e3 * per[c].total, 3) if c in per else '-' for c in columns) + ' |')
    return '\n'.join(lines)


# ------------------------------------------------------------------------------ plots


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


#: One look per model, told apart also where two lines coincide (Model I under Karnopp).
MODEL_STYLES: dict[str, dict[str, Any]] = {
    'III-B': {'color': 'C0', 'ls': '-', 'lw': 1.3},
    'III-A': {'color': 'C1', 'ls': (0, (5, 2)), 'lw': 1.2},
    'II': {'color': 'C2', 'ls': (0, (6, 2, 1, 2)), 'lw': 1.2},
    'I': {'color': 'C3', 'ls': (0, (1, 1.5)), 'lw': 2.0},
    'karnopp': {'color': 'C5', 'ls': '-', 'lw': 0.9, 'alpha': 0.8},
}
#: The static models (no bristle state): their force at rest is set by the sign of v alone.
STATIC_MODELS = ('I', 'karnopp')
#: Their stick band: |v| at most this fraction of the largest |v| (the sign of a velocity
#: dithering about 0 means nothing: the static friction holds any force within +-C there).
STICK_FRACTION = 0.01


def _style(name: str) -> dict[str, Any]:
    return MODEL_STYLES.get(name, {'lw': 1.0})


def _draw_model(ax: Any, x: FloatArray, name: str, force: FloatArray,
                velocity: FloatArray | None) -> None:
    """One model's line; a static model's stick phase as the band it allows, not as chatter.

    Karnopp and Model I give ``+-C`` by the sign of the velocity: at rest, with the velocity
    dithering about 0, their line would jump between the two.
    """
    if name not in STATIC_MODELS or velocity is None:
        ax.plot(x, force, label=name, **_style(name))
        return
    stick = np.abs(velocity) <= STICK_FRACTION * float(np.max(np.abs(velocity)))
    ax.plot(x, np.where(stick, np.nan, force), label=f'{name} (sliding)', **_style(name))
    if np.any(stick):
        level = float(np.median(np.abs(force[stick])))
        ax.fill_between(x, -level, level, where=stick, color=_style(name)['color'],
                        alpha=0.12, lw=0,
                        label=f'{name} at rest: any force within +-{level:.2f} N')


def plot_loops(path: Path, title: str, velocity: FloatArray, measured: FloatArray,
               models: Mapping[str, FloatArray]) -> None:
    """Friction-velocity loops, measured vs each model, zoomed near the origin (002 Fig. 6)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    v_max = float(np.max(np.abs(velocity)))
    for ax, zoom in zip(axes, (False, True), strict=True):
        ax.plot(1e3 * velocity, measured, '.', ms=1.5, color='0.55', label='measured F_int')
        for name, force in models.items():
            ax.plot(1e3 * velocity, force, label=name, **_style(name))
        ax.set_xlabel('velocity [mm/s]')
        ax.set_ylabel('friction [N]')
        ax.grid(alpha=0.3)
        if zoom:
            limit = 0.2 * v_max
            near = np.abs(velocity) <= limit
            span = float(np.max(np.abs(measured[near]))) if np.any(near) else 1.0
            ax.set_xlim(-1e3 * limit, 1e3 * limit)
            ax.set_ylim(-1.1 * span, 1.1 * span)
            ax.set_title('near the origin')
        else:
            ax.set_title(title)
            ax.legend(fontsize=8, markerscale=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_time(path: Path, title: str, stamps: FloatArray, measured: FloatArray,
              models: Mapping[str, FloatArray], *, ylabel: str = 'friction [N]',
              excluded: npt.NDArray[np.bool_] | None = None,
              velocity: FloatArray | None = None,
              measured_label: str = 'measured F_int') -> None:
    """Force (or torque) against time, measured vs each model (excluded shaded, 002 Fig. 7).

    With the velocity given, Karnopp's stick phase is drawn as the band +-C it allows.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(12, 4.5))
    t = stamps - stamps[0]
    if excluded is not None and np.any(excluded):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], excluded.astype(int), [0]])))
        for k, (lo, hi) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
            ax.axvspan(t[lo], t[min(hi, t.size - 1)], color='orange', alpha=0.25,
                       label='cutting (not scored)' if k == 0 else None)
    ax.plot(t, measured, color='0.4', lw=0.8, label=measured_label)
    for name, force in models.items():
        _draw_model(ax, t, name, force, velocity)
    _finish_time_plot(plt, fig, ax, path, title, ylabel, ncol=3)


def _finish_time_plot(plt: Any, fig: Any, ax: Any, path: Path, title: str, ylabel: str, *,
                      ncol: int) -> None:
    """Label, grid, legend and save a plot against time, then close it."""
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=ncol)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_residuals(path: Path, title: str, stamps: FloatArray,
                   residuals: Mapping[str, FloatArray]) -> None:
    """Residual (model - measured) against time, one line per model."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(12, 4.0))
    t = stamps - stamps[0]
    for name, error in residuals.items():
        ax.plot(t, 1e3 * error, label=name, **{**_style(name), 'lw': 0.8})
    _finish_time_plot(plt, fig, ax, path, title, 'model - measured [mN]', ncol=5)


def plot_slow_gain(path: Path, table: Sequence[tuple[float, float]], best: float) -> None:
    """Model II fit RMSE against the slow observer's a1s (the selection criterion)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    a1 = [row[0] for row in table]
    rmse = [1e3 * row[1] for row in table]
    ax.semilogx(a1, rmse, 'o-')
    ax.axvline(best, color='C3', ls='--', label=f'chosen a1s = {best:g} 1/s')
    ax.set_xlabel('slow observer a1s [1/s] (a2s = a1s^2/4)')
    ax.set_ylabel('Model II fit RMSE [mN]')
    ax.grid(alpha=0.3, which='both')
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
