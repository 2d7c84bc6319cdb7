"""What a needle-insertion Rerun recording holds: timelines, entity paths with units, sources.

The one place for these facts: the logger (`views`) writes these entities, the blueprint
(`blueprint`) shows them, the tests and the docs read them. Every time-indexed entity is in
`ENTITY_PATHS` with its meaning, ``[unit]`` and source topic; `unit_of` reads the unit back.
"""

from __future__ import annotations

from needle_common.robot_geometry import JOINT_NAMES

__all__ = [
    'ENTITY_PATHS',
    'EVENT_ENTITY_PATHS',
    'JOINT_ENTITY_PATHS',
    'LOG_TIMELINE',
    'PHASE_NAMES',
    'PLOTS',
    'ROBOT_ENTITY_PATHS',
    'OPTIONAL_SOURCES',
    'SOURCE_ENTITIES',
    'STAMP_TIMELINE',
    'STATIC_ENTITY_PATHS',
    'unit_of',
]

#: Timeline of the message header stamps.
STAMP_TIMELINE = 'stamp'
#: Timeline of the log (bag record / reception) times.
LOG_TIMELINE = 'log_time'

#: needle_msgs/CuttingForce PHASE_* constants, by value.
PHASE_NAMES: tuple[str, ...] = (
    'outside', 'deforming', 'cutting', 'sliding', 'retracting', 'stopped',
)


#: Per-joint position series, ``/joints/<name>``.
JOINT_ENTITY_PATHS: dict[str, str] = {
    f'/joints/{name}': f'joint position {name} [{"m" if "insertion" in name else "rad"}]'
    for name in JOINT_NAMES
}

#: The x-y plots: origin -> (x axis title, y axis title), in display units.
PLOTS: dict[str, tuple[str, str]] = {
    '/loops/slow': ('v_s [mm/s]', 'friction [N]'),
    '/loops/fast': ('v_f [mm/s]', 'friction [N]'),
    '/cutting_vs_depth': ('tip depth [mm]', 'cutting force [N]'),
}

#: Every time-indexed entity the logger writes: path -> what it holds [unit] (source topic).
ENTITY_PATHS: dict[str, str] = {
    # Wrench (geometry_msgs/WrenchStamped, /needle/wrench)
    '/wrench/force': 'wrench force x, y, z [N] (wrench)',
    '/wrench/torque': 'wrench torque x, y, z [N m] (wrench)',
    '/forces/measured': 'axial force force.z [N] (wrench)',
    # needle_msgs/CuttingForce (/needle/cutting_force)
    '/forces/estimate/interaction': 'interaction force F_int [N] (cutting_force)',
    '/forces/estimate/friction': 'friction force the cutting estimator used [N] (cutting_force)',
    '/forces/estimate/cutting': 'tip cutting force F_c [N] (cutting_force)',
    '/forces/estimate/inertial': 'inertial force m*a [N] (cutting_force)',
    '/forces/punctures': 'interaction force at detected punctures [N], markers (cutting_force)',
    '/tip_depth/estimate': 'estimated tip depth [m] (cutting_force)',
    '/phase/estimate': 'estimated phase, PHASE_* value [-] (cutting_force)',
    '/phase_state/estimate': 'estimated phase name at each change [-] (cutting_force)',
    # needle_msgs/InsertionTruth (/needle/sim/truth)
    '/forces/truth/interaction': 'true interaction force [N] (sim/truth)',
    '/forces/truth/friction': 'true friction force [N] (sim/truth)',
    '/torque/truth': 'true friction torque about the needle axis [N m] (sim/truth)',
    '/spin/truth': 'true needle spin rate [rad/s] (sim/truth)',
    '/forces/truth/cutting': 'true cutting force [N] (sim/truth)',
    '/forces/truth/inertial': 'true inertial force [N] (sim/truth)',
    '/forces/truth/puncture': 'true puncture (deformation) force [N] (sim/truth)',
    '/velocity/truth/needle': 'true needle velocity [m/s] (sim/truth)',
    '/velocity/truth/relative': 'true needle-tissue relative velocity [m/s] (sim/truth)',
    '/acceleration/truth': 'true needle acceleration [m/s^2] (sim/truth)',
    '/contact_length/truth': 'true contact length [m] (sim/truth)',
    '/tip_depth/truth': 'true tip depth [m] (sim/truth)',
    '/phase/truth': 'true phase, PHASE_* value [-] (sim/truth)',
    '/phase_state/truth': 'true phase name at each change [-] (sim/truth)',
    # needle_msgs/VelocityEstimate (/needle/velocity)
    '/velocity/fast': 'fast observer velocity v_f [m/s] (velocity)',
    '/velocity/slow': 'slow observer velocity v_s [m/s] (velocity)',
    '/acceleration/estimate': 'observer acceleration [m/s^2] (velocity)',
    '/position/insertion': 'observer insertion position [m] (velocity)',
    # needle_msgs/FrictionEstimate (/needle/friction)
    '/friction/force': 'friction model force F_f [N] (friction)',
    '/friction/bristle_state': 'mean bristle deflection z [m] (friction)',
    '/friction/normal_load': 'normalised normal load F_n(L) [-] (friction)',
    '/friction/relative_velocity': 'relative velocity driving the model [m/s] (friction)',
    '/contact_length/estimate': 'estimated contact length [m] (friction)',
    '/friction/spin_velocity': 'tangential slip omega r driving the model [m/s] (friction)',
    '/torque/estimate': 'predicted friction torque about the needle axis [N m] (friction)',
    '/torque/measured': 'measured torque.z about the needle axis [N m] (wrench)',
    # x-y plots (2D points on the plot's canvas, one per sample, accumulated by the views'
    # time range; see rerun_plots.PlotFrame for the canvas scale)
    '/loops/slow/estimate': 'friction F_f [N] against v_s [mm/s] (friction + velocity)',
    '/loops/slow/truth': 'true friction [N] against true relative velocity [mm/s] (sim/truth)',
    '/loops/fast/estimate': 'friction F_f [N] against v_f [mm/s] (friction + velocity)',
    '/loops/fast/truth': 'true friction [N] against true needle velocity [mm/s] (sim/truth)',
    '/cutting_vs_depth/estimate': 'cutting force F_c [N] against tip depth [mm] '
                                  '(cutting_force)',
    '/cutting_vs_depth/truth': 'true cutting force [N] against true tip depth [mm] (sim/truth)',
    # The robot's reference and the insertion controller (robot_sim profile:=commanded)
    '/position/commanded': "commanded needle_insertion position, the servos' reference [m] "
                           '(joint_commands)',
    '/velocity/commanded': 'insertion velocity the insertion controller commands [m/s] '
                           '(insertion/status)',
    '/events/controller': 'text log: Insert goals started, stopped (why) and ended [-] '
                          '(insertion/status)',
    # Events
    '/events/estimate': 'text log: estimated phase changes and punctures [-] (cutting_force)',
    '/events/truth': 'text log: true phase changes [-] (sim/truth)',
    # 3D robot, downsampled (joint_states through needle_robot_sim forward kinematics)
    '/robot/needle': 'needle line from hub to tip [m] (joint_states)',
    '/robot/tip': 'needle tip point [m] (joint_states)',
    '/robot/links': 'schematic double-parallelogram links and base [m] (joint_states)',
    '/robot/rail': 'insertion rail on the output link [m] (joint_states)',
    '/robot/carriage': 'carriage at the needle hub [m] (joint_states)',
    '/robot/joints': 'pivots of the mechanism [m] (joint_states)',
    '/robot/axial_force': 'force.z drawn along the needle axis at the tip, 5 cm/N (wrench)',
    **JOINT_ENTITY_PATHS,
}

#: Time-indexed entities of the 3D robot view (downsampled joint states).
ROBOT_ENTITY_PATHS: tuple[str, ...] = tuple(p for p in ENTITY_PATHS if p.startswith('/robot/'))

#: Entities with rows only at events (phase changes, punctures), not one per sample.
EVENT_ENTITY_PATHS: tuple[str, ...] = ('/events/estimate', '/events/truth', '/forces/punctures',
                                       '/phase_state/estimate', '/phase_state/truth',
                                       '/events/controller')

#: Static entities: world frame, RCM point, tissue slab, the plots' axes.
STATIC_ENTITY_PATHS: dict[str, str] = {
    '/robot': 'world frame, z up, origin at the RCM',
    '/robot/rcm': 'remote centre of motion point',
    '/robot/tissue': 'tissue slab below the RCM (when its surface offset is known)',
    **{f'{plot}/axes/{part}': f'{plot} plot {what}' for plot in PLOTS
       for part, what in (('frame', 'frame and zero lines'), ('grid', 'grid lines'),
                          ('labels', 'tick labels and axis titles'),
                          ('legend', 'legend: estimate and truth'))},
}

#: Which topic feeds which entities (for "missing topic" reports).
SOURCE_ENTITIES: dict[str, tuple[str, ...]] = {
    'joint_states': tuple(p for p in ENTITY_PATHS if p.startswith(('/joints/', '/robot/'))
                          and p != '/robot/axial_force'),
    'wrench': ('/wrench/force', '/wrench/torque', '/forces/measured', '/robot/axial_force',
               '/torque/measured'),
    'velocity': ('/velocity/fast', '/velocity/slow', '/acceleration/estimate',
                 '/position/insertion'),
    'friction': tuple(p for p in ENTITY_PATHS if p.startswith('/friction/'))
    + ('/contact_length/estimate', '/loops/slow/estimate', '/loops/fast/estimate',
       '/torque/estimate'),
    'cutting_force': tuple(p for p in ENTITY_PATHS
                           if 'estimate' in p and p.startswith(('/forces/', '/tip_depth',
                                                                '/phase', '/cutting')))
    + ('/forces/punctures', '/events/estimate'),
    'sim/truth': tuple(p for p in ENTITY_PATHS if '/truth' in p),
    'joint_commands': ('/position/commanded',),
    'insertion/status': ('/velocity/commanded', '/events/controller'),
}
#: Sources only a commanded run has (robot_sim profile:=commanded, insertion_controller): their
#: absence from a bag or the graph is not reported.
OPTIONAL_SOURCES: tuple[str, ...] = ('joint_commands', 'insertion/status')


def unit_of(path: str) -> str:
    """The unit of an entity, from its `ENTITY_PATHS` description (``[N]`` -> ``N``)."""
    desc = ENTITY_PATHS[path]
    return desc[desc.rindex('[') + 1:desc.rindex(']')]
