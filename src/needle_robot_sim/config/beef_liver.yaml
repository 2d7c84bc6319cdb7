# Beef liver (002 Fig. 8c-d, Table 7): softest, friction ~ one viscous term
# ROS 2 parameter file for needle_robot_sim's robot_sim node (also read by
# needle_robot_sim.simulator.load_preset). SI units; paper values in mm are converted here
# (N/mm -> x1e3 N/m, N s/mm -> x1e3 N s/m, s/mm -> x1e3 s/m, mm -> x1e-3 m).
# Parameters not listed keep the code defaults (robot servos, encoders, F/T sensor: see
# needle_robot_sim/robot.py docstrings for their sources).
/**/robot_sim:
  ros__parameters:
    tissue.thickness: 0.076            # 76 mm phantom as in 002
    tissue.load_profile: isosceles
    tissue.ramp_width: 0.0025          # 2.5 mm (002)
    tissue.reference_length: 0.076     # F_n(76 mm) = 1
    tissue.layer_depths: [0.0]
    tissue.puncture_force: 0.5         # N, suite's choice (soft phantom, between 003's 0.53-0.72 N)
    tissue.mu1: 30.0                   # N/m, suite's choice (softer than 004's 34.3)
    tissue.mu2: 30.0                   # N/m
    tissue.eta: 40.0                   # N s/m
    tissue.cutting_et: 2400.0          # N/m^2 (004 Table II)
    tissue.cutting_er: 30.0            # E_R = mu2 -> deep cutting 4 tan(10 deg) E_R^2/E_T = 0.26 N
    tissue.cutting_b1: 70.0            # 0.07 /mm (004)
    tissue.cutting_b2: 0.0051          # 5.1 mm (004)
    tissue.cutting_b3: 500000000.0           # 500 N/mm^2 (004)
    # --- needle A: 18 GA (001/002 used 18 GA needles)
    needle.mass: 0.044058              # 44.058 g needle + holder (002)
    needle.outer_diameter: 0.00127     # 18 GA (002 needle A): 1.27 mm; r = 0.635 mm, the spin's lever arm
    needle.length: 0.2                 # m, suite's choice
    needle.bevel_angle: 0.3490658503988659   # 20 deg (004)
    needle.tip_type: conical           # 002: cone tips (no transverse tip force)
    # --- friction: 002: "represented approximately by a single viscous term", no hysteresis vs
    # the relative velocity, no Stribeck effect (blood lubrication). No parameters given:
    # mu_s = mu_c small, viscous term dominant.
    tissue.sigma0: 800.0               # N/m
    tissue.sigma1: 100.0               # N s/m
    tissue.sigma2: 20.0                # N s/m
    tissue.mu_s: 0.02                  # N
    tissue.mu_c: 0.02                  # N
    tissue.alpha: 0.0                  # s/m (no Stribeck)
    # --- tissue motion: the most deformable tissue of 002 (E = 1.89 kPa vs 5.57 kPa gelatin),
    # "a very slow velocity observer": more lag than gelatin (~20 deg at 0.1 Hz). Suite's choice.
    tissue.bodies: 3
    tissue.mass: 0.08                  # kg
    tissue.stiffness: 35.0             # N/m
    tissue.damping: 3.0                # N s/m
    profile: identification
    profile.frequency: 0.1
    profile.amplitude: 0.025
    profile.cycles: 4.0
