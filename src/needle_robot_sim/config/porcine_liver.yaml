# Porcine liver (003: Hing et al. 2007)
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
    tissue.thickness: 0.12             # m, suite's choice (insertions ~90 mm deep)
    tissue.load_profile: isosceles
    tissue.ramp_width: 0.0025          # 2.5 mm (002)
    tissue.reference_length: 0.076     # F_n(76 mm) = 1
    # internal layers: 003 Fig. 16 shows major internal punctures (vessels, capsule boundaries);
    # two boundaries at 35 and 65 mm, suite's choice of depths
    tissue.layer_depths: [0.0, 0.035, 0.065]
    # N: surface 0.72 N at 1.016 mm/s (003 Table 4); internal: suite's choice, above the cutting
    # force (0.36 N) so that their ruptures show as 003's internal "major punctures" (Fig. 11, 16)
    tissue.puncture_force: [0.72, 0.7, 0.7]
    # SLS: tau = eta/mu1 = 0.922 s = 1/1.0841 s, the relaxation rate of 003 eq. 2; mu2 = 42 N/m
    # puts the 0.72 N puncture near 17 mm (003 Table 7 uses a 17 mm displacement). mu1 chosen.
    tissue.mu1: 100.0                  # N/m
    tissue.mu2: 42.0                   # N/m
    tissue.eta: 92.2                   # N s/m
    # cutting: deep limit 4 tan(10 deg) E_R^2/E_T = 0.36 N, 003 Table 5's mean at 1.016 mm/s
    # (0.46/0.44 N at 12.7/25.4 mm/s)
    tissue.cutting_et: 3456.0          # N/m^2
    tissue.cutting_er: 42.0            # E_R = mu2
    tissue.cutting_b1: 70.0            # 004 Table II
    tissue.cutting_b2: 0.0051
    tissue.cutting_b3: 500000000.0
    # a slow crack presses the tissue ahead beyond the cutting force before it gives way (003
    # sec. 4.5: more internal punctures at slow speed, more compression to relax in the hold):
    # Q exp(-v/v_c) at crack speed v, the excess of 003 Table 4's rupture force over 25.4 mm/s's
    # (0.19 N at 1.016 mm/s, 0.01 N at 12.7 mm/s: Q = 0.245 N, v_c = 4 mm/s)
    tissue.slow_crack_compression: 0.245     # N
    tissue.slow_crack_speed: 0.004           # m/s
    tissue.slow_crack_length: 0.01           # m, suite's choice (003 Fig. 16: ten internal
                                             # punctures in an insertion, ~ one per 10 mm here)
    tissue.slow_crack_relaxation_time: 0.5   # s, suite's choice: with the tip zone's SLS the
                                             # 1.016 mm/s hold decays at ~0.8 1/s (003 eq. 2)
    # friction: 003 gives no LuGre values; liver-like (002: viscous, little Stribeck) with a
    # level giving ~1 N total at 90 mm as in 003's relaxation steady state (C ~ 1 N, eq. 2-4)
    tissue.sigma0: 2000.0              # N/m
    tissue.sigma1: 100.0               # N s/m
    tissue.sigma2: 20.0                # N s/m
    tissue.mu_s: 0.55                  # N
    tissue.mu_c: 0.5                   # N
    tissue.alpha: 50.0                 # s/m
    tissue.bodies: 3
    tissue.mass: 0.1                   # kg
    tissue.stiffness: 300.0            # N/m
    tissue.damping: 60.0               # N s/m
    # --- needle A: 18 GA Cook, bevel tip
    needle.mass: 0.044058              # 44.058 g needle + holder (002)
    needle.outer_diameter: 0.00127     # 18 GA (002 needle A): 1.27 mm; r = 0.635 mm, the spin's lever arm
    needle.length: 0.2                 # m, suite's choice
    needle.bevel_angle: 0.3490658503988659   # 20 deg (004)
    needle.tip_type: bevel
    # --- profile: 003 constant-speed insertion to ~90 mm, hold (relaxation), withdrawal
    profile: insert_hold_retract
    profile.speed: 0.001016            # 1.016 mm/s (003; also 12.7e-3 and 25.4e-3)
    profile.depth: 0.09                # 90 mm
    profile.hold_time: 10.0            # s, relaxation (003 Fig. 19-21)
    profile.acceleration: 0.05         # m/s^2
