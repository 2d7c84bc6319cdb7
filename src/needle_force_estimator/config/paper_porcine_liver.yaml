# Paper-faithful estimator for needle_robot_sim's porcine_liver preset (003, Hing et al. 2007;
# the reference bags insert_*): the papers' estimator (001 slow observer as the relative velocity,
# 002 Model III-B driven by it), with the tissue's own LuGre values per unit load
# (needle_robot_sim/config/porcine_liver.yaml), i.e. what a perfect identification would return.
# The suite's estimator for this tissue is porcine_liver.yaml.
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
    fast_gains: [40.0, 400.0]     # 001
    slow_gains: [9.0, 20.25]      # 001: a1s = 9 for soft tissue (5 % gelatin), critically damped
    offline_velocity: causal      # the papers' causal observers offline too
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
    velocity_source: slow
    bristle_drive: velocity      # 002: the bristle state integrates the (slow) velocity
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # 44.058 g needle A + holder (002)
    entry_position: 0.0
