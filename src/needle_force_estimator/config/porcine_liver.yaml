# Estimator parameters for porcine liver (003, Hing et al. 2007) with needle A (18 GA): the
# bags/insert_1mm_s, insert_12mm_s and insert_25mm_s reference bags (needle_robot_sim's
# porcine_liver preset). Every number is one a user can get without the simulator's internals:
# weighed, measured on the specimen, fitted to the bags' encoders and wrench, or published.
# The suite's estimator (the defaults once a tissue state is known; paper_porcine_liver.yaml is
# the papers'): bristles driven by the encoder displacement (deadband: one encoder count, learnt),
# a Kelvin-Voigt tissue state dragged by the friction (it also moves the tissue surface, so the
# contact is the encoder's less x_t), the encoder velocity in the velocity terms.
# Friction and tissue (Model III-B, sigma0..lambda, tissue_stiffness, tissue_damping): fitted by
# identify to the retractions of insert_12mm_s and insert_25mm_s (the tip behind its deepest
# point: the interaction force is friction only), the model run over the whole bag, with this
# file as BASE (its mass, contact geometry and options; the starts come from the data):
#   ros2 run needle_force_estimator identify bags/insert_12mm_s bags/insert_25mm_s \
#       --params-file $CFG/porcine_liver.yaml --output fitted.yaml --report report \
#       --tip-free --no-stribeck --model III-B --no-cycles --starts 3
# (pooled fit RMSE 13.3 mN over 9393 samples). Two constant speeds cannot separate a Stribeck
# hump from mu_c: none is fitted (mu_s = mu_c, alpha = 0). Karnopp C, B: the earlier straight-
# line fit of F/F_n against the retraction speed (docs/presets.md).
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
    fast_gains: [40.0, 400.0]     # 001
    slow_gains: [9.0, 20.25]      # 001: a1s = 9 for soft tissue, critically damped
    offline_velocity: zero_lag    # process_bag: forward-backward needle velocity (no lag)
    zero_lag_cutoff: 80.0         # Hz
/**/friction_estimator:
  ros__parameters:
    model: III-B
    sigma0: 1048                  # N/m, fitted (identify, above)
    sigma1: 56.61                 # N s/m, fitted
    sigma2: 18.94                 # N s/m, fitted
    mu_c: 0.5227                  # N, fitted
    mu_s: 0.5227                  # N, = mu_c (--no-stribeck)
    alpha: 0                      # s/m (--no-stribeck)
    lambda: 0.5                   # fitted (its lower bound: beta(L) barely matters here)
    ramp_width: 0.0025            # m, 2.5 mm (002)
    reference_length: 0.076       # m, F_n(76 mm) = 1 (the normalisation of the fit)
    karnopp_coulomb: 0.546        # N, C: line fit of F/F_n at the retraction speeds
    karnopp_viscous: 22.05        # N s/m, B: the same line
    contact_mode: detected        # entry = contact onset before the first puncture (cutting_estimator)
    entry_position: 0.0           # m, until the entry is detected
    tissue_thickness: 0.12        # m, the specimen's thickness (measured)
    tissue: kelvin_voigt          # a Kelvin-Voigt tissue state, fitted (identify, above)
    tissue_stiffness: 339.9       # N/m, fitted (identify, above)
    tissue_damping: 51.62         # N s/m, fitted
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # kg, 44.058 g needle A + holder, weighed (002)
    entry_position: 0.0           # m, the tip at the liver surface at insertion position 0
    puncture_step: 0.1            # N: the surface's rupture also as a one-sample step (the
                                  # friction that takes over may exceed the tip load: cutting.py)
