# The suite's estimator (issue 15) for needle_robot_sim's porcine_liver preset (003, Hing et al. 2007;
# the reference bags insert_*): the papers' estimator (001 slow observer as the relative velocity,
# 002 Model III-B driven by it), with the tissue's own LuGre values per unit load
# (needle_robot_sim/config/porcine_liver.yaml), i.e. what a perfect identification would return.
# Beyond the papers (paper_porcine_liver.yaml is the papers'): bristles driven by the encoder
# displacement, a Kelvin-Voigt tissue state (the preset's tissue.stiffness/damping), needle
# velocity in the velocity terms (zero-lag offline).
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
    fast_gains: [40.0, 400.0]     # 001
    slow_gains: [9.0, 20.25]      # 001: a1s = 9 for soft tissue (5 % gelatin), critically damped
    offline_velocity: zero_lag    # process_bag: forward-backward needle velocity (no lag)
    zero_lag_cutoff: 80.0         # Hz
/**/friction_estimator:
  ros__parameters:
    model: III-B
    sigma0: 2000.0
    sigma1: 100.0
    sigma2: 20.0
    mu_s: 0.55
    mu_c: 0.5
    alpha: 50.0
    lambda: 5.0
    ramp_width: 0.0025
    reference_length: 0.076
    karnopp_coulomb: 0.5
    karnopp_viscous: 20.0
    contact_mode: detected       # entry = contact onset before the first puncture (cutting_estimator)
    entry_position: 0.0
    tissue_thickness: 0.12
    velocity_source: fast        # the needle velocity: the tissue state supplies the tissue's
    bristle_drive: displacement  # bristles follow the encoder displacement
    displacement_deadband: 2.5e-7  # one insertion-encoder count (2 mm lead / 8000 counts)
    tissue_stiffness: 300.0      # N/m
    tissue_damping: 60.0         # N s/m
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # 44.058 g needle A + holder (002)
    entry_position: 0.0
