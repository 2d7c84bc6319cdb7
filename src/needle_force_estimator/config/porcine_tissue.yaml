# Estimator parameters for needle_robot_sim's porcine_tissue preset (004, Khadem et al. 2016):
# needle A (18 GA) into porcine tissue, insertion through the surface at insertion position 0,
# tissue 120 mm thick. The friction model is Model III-B with the tissue's own LuGre values per
# unit load (needle_robot_sim/config/porcine_tissue.yaml: 004 Table II scaled by L_id - w), i.e.
# a lumped model given the parameters of the distributed truth -- what a perfect identification
# would return. Used by `make demo`.
# The suite's estimator, beyond the papers (issue 15; paper_porcine_tissue.yaml is the papers'):
# the bristle state follows the encoder displacement (no lag), the tissue is a Kelvin-Voigt body
# dragged by the friction (its stiffness and damping: the preset's tissue.stiffness/damping,
# what an identification of the tissue returns), the velocity terms use the needle velocity
# (live: the fast observer; process_bag: zero-lag, forward-backward).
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
    sigma0: 10400.0
    sigma1: 514.5
    sigma2: 13.2
    mu_s: 1.066
    mu_c: 0.573
    alpha: 97.4
    lambda: 5.0
    ramp_width: 0.0025
    reference_length: 0.076
    karnopp_coulomb: 0.573
    karnopp_viscous: 13.2
    contact_mode: detected       # entry = contact onset before the first puncture (cutting_estimator)
    entry_position: 0.0
    tissue_thickness: 0.12
    velocity_source: fast        # the needle velocity: the tissue state supplies the tissue's
    bristle_drive: displacement  # bristles follow the encoder displacement
    displacement_deadband: 2.5e-7  # one insertion-encoder count (2 mm lead / 8000 counts)
    velocity_filter: 0.002        # s: the velocity terms take the encoder velocity (2 ms low-pass)
    tissue_stiffness: 400.0      # N/m
    tissue_damping: 300.0        # N s/m
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # 44.058 g needle A + holder (002)
    entry_position: 0.0
    puncture_step: 0.1            # N: the surface's rupture also as a one-sample step (the
                                  # friction that takes over may exceed the tip load: cutting.py)
