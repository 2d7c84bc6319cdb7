# Gellan gum tissue A + needle B (002 Table 1 case 2)
# ROS 2 parameter file for needle_robot_sim's robot_sim node (also read by
# needle_robot_sim.simulator.load_preset). SI units; paper values in mm are converted here
# (N/mm -> x1e3 N/m, N s/mm -> x1e3 N s/m, s/mm -> x1e3 s/m, mm -> x1e-3 m).
# Parameters not listed keep the code defaults (robot servos, encoders, F/T sensor: see
# needle_robot_sim/robot.py docstrings for their sources).
/**/robot_sim:
  ros__parameters:
    # --- geometry: 002 Fig. 5, phantom thickness 76 mm, needle passes through it
    tissue.thickness: 0.076            # 76 mm (002, identification setup)
    tissue.load_profile: isosceles     # Model III-B load shape (002 eq. 17), best overall in 002
    tissue.ramp_width: 0.0025          # w = 2.5 mm (002)
    tissue.reference_length: 0.076     # L_id = 76 mm: F_n(L_id) = 1 (002 identified with F_n = 1 N)
    tissue.layer_depths: [0.0]
    # --- tissue motion: Gellan is stiff (002 identified it without tissue-motion
    # compensation). LuGre's sigma1*dz/dt term gives a high-frequency friction slope of
    # sigma1*v*g'(v)/g(v) ~ -320 N s/m per unit load at 11 mm/s (non-passive for these
    # parameters), so the tissue damping must exceed it or tissue and needle stick-slip
    # violently (math.md, numerical trap). Suite's choice; lag of v_rel ~0.7 deg at 0.1 Hz.
    tissue.bodies: 2
    tissue.mass: 0.05                  # kg, suite's choice
    tissue.stiffness: 300.0            # N/m
    tissue.damping: 1000.0             # N s/m
    # --- puncture/cutting: 002 gives none for Gellan (the track is pre-cut); 004 Table I/II
    # porcine values stand in so insertions into fresh Gellan still puncture and cut.
    tissue.puncture_force: 1.284       # N (004)
    tissue.mu1: 34.3                   # 0.0343 N/mm (004 Table I)
    tissue.mu2: 55.7                   # 0.0557 N/mm
    tissue.eta: 66.5                   # 0.0665 N s/mm
    tissue.cutting_et: 2400.0          # 2.4e-3 N/mm^2 (004 Table II)
    tissue.cutting_er: 55.7            # E_R = mu2
    tissue.cutting_b1: 70.0            # 0.07 /mm
    tissue.cutting_b2: 0.0051          # 5.1 mm
    tissue.cutting_b3: 500000000.0           # 500 N/mm^2
    # --- needle B: 22 GA Covidien, conical tip (002)
    needle.mass: 0.013128              # 13.128 g needle + holder (002)
    needle.outer_diameter: 0.0007176   # 22 GA (002 needle B): 0.7176 mm; r = 0.359 mm, the spin's lever arm
    needle.length: 0.2                 # m, suite's choice
    needle.bevel_angle: 0.3490658503988659   # 20 deg (004)
    needle.tip_type: conical
    # --- local LuGre parameters per unit load: 002 Tables 2-4, Model III-B, case 2
    # (math.md table: sigma0 N/m, sigma1 N s/m, sigma2 N s/m (paper's N s/mm), mu N, alpha s/m)
    tissue.sigma0: 559.0
    tissue.sigma1: 255.0
    tissue.sigma2: 12.0
    tissue.mu_s: 0.45
    tissue.mu_c: 0.018
    tissue.alpha: 74.0
    # --- profile: 002 Table 1 case 2: f_in = 0.08 Hz, d_in = 25 mm (amplitude,
    # 002: "maximum amplitude"), tip 50 mm beyond the far face, four cycles (002)
    profile: identification
    profile.frequency: 0.08
    profile.amplitude: 0.025
    profile.cycles: 4.0
    profile.outside_distance: 0.05
