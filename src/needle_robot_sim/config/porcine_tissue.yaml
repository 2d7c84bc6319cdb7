# Porcine tissue (004: Khadem et al. 2016, Tables I-II)
# ROS 2 parameter file for needle_robot_sim's robot_sim node (also read by
# needle_robot_sim.simulator.load_preset). SI units; paper values in mm are converted here
# (N/mm -> x1e3 N/m, N s/mm -> x1e3 N s/m, s/mm -> x1e3 s/m, mm -> x1e-3 m).
# Parameters not listed keep the code defaults (robot servos, encoders, F/T sensor: see
# needle_robot_sim/robot.py docstrings for their sources).
/**/robot_sim:
  ros__parameters:
    # the servo dithers by a few encoder counts (~0.3 mm/s) while holding: below 0.8 mm/s the
    # needle counts as stopped, the tip pressing the front (its force relaxes, SLS) instead of
    # flickering between cutting and sliding
    tissue.stop_velocity: 0.0008
    tissue.thickness: 0.12             # m, suite's choice (004 inserted ~100 mm)
    tissue.load_profile: isosceles
    tissue.ramp_width: 0.0025          # 2.5 mm (002)
    tissue.reference_length: 0.076     # F_n(76 mm) = 1: per-length values x (76 - 2.5) mm
    tissue.layer_depths: [0.0, 0.082]  # second puncture at 82 mm (004 Fig. 9b)
    tissue.puncture_force: [1.284, 1.3]  # N: 1.284 +- 0.146 N (004); the layer at 82 mm: suite's
                                       # choice, above the cutting force (0.91 N) so its rupture
                                       # shows as 004 Fig. 9b's second puncture
    # SLS of the surface: 004 Table I; of the layer: 4x as stiff (suite's choice: a membrane the
    # tip presses ~1 mm before it ruptures; the same time constant)
    tissue.mu1: [34.3, 137.2]          # 0.0343 N/mm (004 Table I)
    tissue.mu2: [55.7, 222.8]          # 0.0557 N/mm
    tissue.eta: [66.5, 266.0]          # 0.0665 N s/mm (tau1 = eta/mu1 = 1.9388 s, Table I)
    tissue.cutting_et: 2400.0          # E_T = 2.4e-3 N/mm^2 (004 Table II)
    tissue.cutting_er: 55.7            # E_R = mu2 (004) -> eq. 32: 0.911 N
    tissue.cutting_b1: 70.0            # b1 = 0.07 /mm
    tissue.cutting_b2: 0.0051          # b2 = 5.1 mm
    tissue.cutting_b3: 500000000.0           # b3 = 500 N/mm^2
    # friction (004 Table II, P = insertion direction, per unit needle length; the extracted
    # table is scrambled, values picked so the per-length friction matches Fig. 7's ~0.01 N/mm):
    # sigma0 0.1415 N/mm^2, sigma1 0.0070 N s/mm^2, fs 0.0145 N/mm, fc 0.0078 N/mm,
    # Upsilon 0.0974 s/mm; sigma2 = 1.8e-4 N s/mm^2 (suite's choice: Fig. 7 peak ~0.015 N/mm at
    # 40 mm/s). Per unit load: x 73.5 mm (L_id - w), then mm -> m.
    tissue.sigma0: 10400.0             # 0.1415 * 73.5 N/mm
    tissue.sigma1: 514.5               # 0.0070 * 73.5 N s/mm
    tissue.sigma2: 13.2                # 1.8e-4 * 73.5 N s/mm
    tissue.mu_s: 1.066                 # 0.0145 * 73.5 N
    tissue.mu_c: 0.573                 # 0.0078 * 73.5 N
    tissue.alpha: 97.4                 # 0.0974 s/mm
    # tissue motion: suite's choice; damping above the (sigma1-amplified) Stribeck slope
    tissue.bodies: 3
    tissue.mass: 0.1                   # kg
    tissue.stiffness: 400.0            # N/m
    tissue.damping: 300.0              # N s/m (above sigma1*v*|g'|/g ~ 86 N s/m per unit load at 5 mm/s)
    # --- needle A: 18 GA Cook, bevel tip (004: 20 deg bevel)
    needle.mass: 0.044058              # 44.058 g needle + holder (002)
    needle.outer_diameter: 0.00127     # 18 GA (002 needle A): 1.27 mm; r = 0.635 mm, the spin's lever arm
    needle.length: 0.2                 # m, suite's choice
    needle.bevel_angle: 0.3490658503988659   # 20 deg (004)
    needle.tip_type: bevel
    # --- profile: 004 Fig. 9a, 5 mm/s insertion and retraction, ~100 mm deep
    profile: insert_hold_retract
    profile.speed: 0.005               # 5 mm/s
    profile.depth: 0.1                 # 100 mm
    profile.hold_time: 5.0             # s
    profile.acceleration: 0.1          # m/s^2
