"""The Rerun views' one visual language: colours and the time series' styles.

Estimates in colour, the simulator's truth in light grey (`TRUTH_COLOR`, translucent over the
estimates), the measured force in orange, detected punctures as magenta crosses.
"""

from __future__ import annotations

from typing import Any

import rerun as rr

from needle_common.robot_geometry import JOINT_NAMES

__all__ = ['ARROW_SCALE', 'COLORS', 'COMMAND_COLOR', 'JOINT_COLORS', 'MEASURED_COLOR', 'MM',
           'PUNCTURE_COLOR', 'TRUTH_ALPHA', 'TRUTH_COLOR', 'series_style']

#: Colour of the simulator's truth, everywhere (thin light-grey lines, grey points); the
#: time series draw it translucent, over the estimates.
TRUTH_COLOR = (200, 200, 200)
TRUTH_ALPHA = 150
MEASURED_COLOR = (255, 160, 30)
PUNCTURE_COLOR = (255, 0, 255)
#: What was commanded (the robot's reference, the controller's velocity): thin white, so the
#: actual motion shows against it.
COMMAND_COLOR = (250, 250, 250)
COLORS = {
    'interaction': (70, 150, 255), 'friction': (60, 200, 60), 'cutting': (240, 70, 70),
    'inertial': (190, 130, 240), 'fast': (70, 150, 255), 'slow': (0, 210, 210),
    'relative_velocity': (240, 200, 0), 'estimate': (70, 150, 255),
    'bristle_state': (60, 200, 60), 'normal_load': (60, 200, 60), 'insertion': (0, 210, 210),
}
JOINT_COLORS = [(240, 70, 70), (60, 200, 60), (70, 150, 255), (240, 200, 0), (190, 130, 240)]
MM = 1e3  # the x-y plots draw velocities and depths in mm(/s)
#: The force arrow in the 3D view [m/N].
ARROW_SCALE = 0.05


def series_style(path: str) -> Any:
    """The static style of a time series entity: names, widths and colours."""
    if path == '/forces/punctures':
        return rr.SeriesPoints(markers='cross', marker_sizes=10.0, names='puncture detected',
                               colors=[PUNCTURE_COLOR])
    if path in ('/wrench/force', '/wrench/torque'):
        return rr.SeriesLines(names=['x', 'y', 'z'], widths=2.0,
                              colors=[(240, 70, 70), (60, 200, 60), (70, 150, 255)])
    leaf = path.rsplit('/', 1)[1]
    if '/truth' in path:
        name = 'truth deformation' if leaf == 'puncture' else 'truth'
        color = (140, 140, 140) if leaf == 'puncture' else TRUTH_COLOR
        return rr.SeriesLines(names=name, widths=1.0, colors=[(*color, TRUTH_ALPHA)])
    if path.startswith('/joints/'):
        return rr.SeriesLines(names=leaf, widths=2.0,
                              colors=[JOINT_COLORS[JOINT_NAMES.index(leaf)]])
    names = {'/forces/measured': 'measured force.z',
             '/position/commanded': 'commanded (reference)',
             '/velocity/commanded': 'commanded (controller)',
             '/forces/estimate/friction': "estimate (cutting's)",
             '/friction/force': 'estimate (model)', '/velocity/fast': 'v_f estimate',
             '/velocity/slow': 'v_s estimate',
             '/friction/relative_velocity': 'friction model input',
             '/position/insertion': 'observer position', '/friction/bristle_state': 'z',
             '/friction/normal_load': 'F_n(L)', '/torque/measured': 'measured torque.z',
             '/torque/estimate': 'estimate (model)',
             '/friction/spin_velocity': 'omega r (model input)'}
    colors = {'/forces/measured': MEASURED_COLOR, '/torque/measured': MEASURED_COLOR,
              '/forces/estimate/friction': (170, 230, 90),
              '/position/commanded': COMMAND_COLOR, '/velocity/commanded': COMMAND_COLOR,
              '/friction/force': COLORS['friction']}
    color = colors.get(path, COLORS.get(leaf, COLORS['estimate']))
    width = 1.0 if path in ('/forces/measured', '/torque/measured', '/position/commanded',
                            '/velocity/commanded') else 2.0  # thin over what it is about
    return rr.SeriesLines(names=names.get(path, 'estimate'), widths=width, colors=[color])
