"""The text ``identify`` writes: FITTED.yaml's header and report.md's sections (no rclpy).

The tables themselves are :mod:`.report`'s; the values come from :mod:`.fit`'s fits over
:mod:`.recording`'s recordings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..core.friction_config import FrictionConfig
from ..core.observer import slow_fast_response
from ..offline.whole_bag import Configs
from . import fit as ident
from . import recording, torque
from . import report as rep

__all__ = ['fitted_header', 'identify_report', 'torque_report']


def fitted_header(params_file: str, bags: Sequence[str], primary: str,
                  slow_gains: list[float] | None) -> str:
    """FITTED.yaml's header: where its values come from, how to run the other models."""
    gains = f'slow_gains [{slow_gains[0]:g}, {slow_gains[1]:g}]' if slow_gains else 'observer kept'
    return (f'Written by identify from {", ".join(bags)}\n'
            f'(BASE {Path(params_file).name}); friction_estimator: Model {primary}; '
            f'{gains}.\n'
            'friction_estimator_<model> sections: the other fitted models, for a node run as\n'
            '  --ros-args -r __node:=friction_estimator_model_ii --params-file THIS.yaml')


def identify_report(params_file: str, output: str | None, starts: int,
                    recordings: Sequence[recording.Recording], models: Sequence[str],
                    pooled: dict[str, ident.Fit], cycle_fits: dict[str, list[ident.Fit]],
                    rmse: dict[str, dict[str, recording.RmseRow]],
                    slow_gains: list[float] | None, gain_table: list[tuple[float, float]],
                    configs: Configs) -> list[str]:
    """report.md's sections up to the per-bag plots, as lines."""
    names = [rec.name for rec in recordings]
    lines = ['# Friction identification', '',
             f'Bags: {", ".join(names)}. BASE: `{params_file}`. Output: `{output}`.',
             f'Velocity driving the models: `{configs.friction.source}`; contact mode '
             f'`{configs.friction.contact_mode}`; needle mass {recordings[0].mass:g} kg.',
             'Fit: output error of the simulated friction (the nodes\' kernel) against '
             'F_int = force.z - m*a, scipy least_squares under physical bounds, starts from the '
             f'data ({starts} starts). Pooled = all bags at once: the values written to the '
             'parameter file; per cycle = each motion cycle fitted alone from the pooled values '
             '(mean +- std over the cycles, as 002 Tables 2-4).', '']
    if slow_gains:
        response = []
        for rec in recordings:
            period = float(np.median(np.diff(rec.joint_stamps)))
            frequency = recording.excitation_frequency(rec)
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


def torque_report(report: Path, recordings: Sequence[recording.Recording],
                  configs: Mapping[str, FrictionConfig], pooled: Mapping[str, ident.Fit]
                  ) -> list[str]:
    """report.md's section on the torque output of the spinning recordings, and its plots.

    Per spinning recording ``torque_<bag>.png``: ``torque.z`` less the bias fitted with the first
    model (over the whole recording), against each dynamic model's friction torque.
    """
    spinning = [rec for rec in recordings if rec.torque_z is not None]
    if not spinning:
        return []
    dynamic = [m for m in configs if m in ident.DYNAMIC_MODELS]
    lines = ['## The torque output (a spinning needle)', '',
             'torque.z fitted as a second output (docs/models.md, identification with a spinning '
             'needle): the sensor bias as a piecewise-linear curve (a knot every '
             f'{torque.BIAS_INTERVAL:g} s) fitted with the model, each output\'s residual divided '
             'by its noise learnt from the fit (the RMS of its residual).', '',
             '| model | force noise s_F [mN] | torque noise s_T [uN m] | force RMSE [mN] | '
             'torque RMSE [uN m] |', '|---|---|---|---|---|']
    for model in dynamic:
        fit = pooled[model]
        if fit.noise is not None:
            lines.append(f'| {model} | {1e3 * fit.noise[0]:.2f} | {1e6 * fit.noise[1]:.2f} | '
                         f'{1e3 * fit.rmse:.2f} | {1e6 * fit.torque_rmse:.2f} |')
    lines.append('')
    for rec in spinning:
        assert rec.torque_z is not None
        everywhere = np.ones(rec.size, dtype=bool)
        bias = torque.BiasProjection(rec.stamps, everywhere)
        modelled = {m: ident.simulate_outputs(rec, configs[m])[1] for m in dynamic}
        first = modelled[dynamic[0]] if dynamic else np.zeros(rec.size)
        measured = rec.torque_z - bias.bias(first, rec.torque_z)
        rep.plot_time(report / f'torque_{rec.name}.png',
                      f'{rec.name}: friction torque (torque.z less its fitted bias)', rec.stamps,
                      measured, modelled, ylabel='torque [N m]',
                      measured_label='measured torque.z less its bias')
        lines += [f'![torque](torque_{rec.name}.png)', '']
    return lines
