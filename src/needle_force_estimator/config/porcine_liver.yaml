# Estimator parameters for porcine liver (003, Hing et al. 2007) with needle A (18 GA): the
# bags/insert_1mm_s, insert_12mm_s and insert_25mm_s reference bags (needle_robot_sim's
# porcine_liver preset). Every number is one a user can get without the simulator's internals:
# weighed, measured on the specimen, fitted to the bags' encoders and wrench, or published.
# Friction: Model III-B; mu_c and sigma2 fitted to the steady retraction of insert_12mm_s and
# insert_25mm_s (friction only: F_int = force.z - m a over the estimator's RETRACTING phase,
# divided by the III-B normal load F_n(tip_depth), against the retraction speed; the two speeds
# give F/F_n = 0.826 N at 12.70 mm/s and 1.106 N at 25.39 mm/s -> mu_c 0.546 N,
# sigma2 22.05 N s/m). See docs/presets.md for the commands.
# The suite's estimator beyond the papers (issue 15; paper_porcine_liver.yaml is the papers'):
# bristles driven by the encoder displacement, a Kelvin-Voigt tissue state dragged by the
# friction, the needle velocity in the velocity terms (zero-lag offline). The tissue's stiffness
# and damping are needle_robot_sim's porcine_liver tissue.stiffness/damping, standing in for an
# identification of the tissue (identify does not fit them yet).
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
    # presliding (sigma0, sigma1) shows only at reversals, which constant-speed insertions do
    # not excite: 004 Table II (porcine tissue, the same needle), per unit load as in
    # porcine_tissue.yaml (x (76 - 2.5) mm)
    sigma0: 10400.0               # N/m: 0.1415 N/mm^2 x 73.5 mm (004)
    sigma1: 514.5                 # N s/m: 0.0070 N s/mm^2 x 73.5 mm (004)
    sigma2: 22.05                 # N s/m: fitted slope of F/F_n against speed (retraction)
    mu_c: 0.546                   # N: fitted intercept of F/F_n at zero speed (retraction)
    # constant speeds cannot separate a Stribeck hump from mu_c: none (mu_s = mu_c, so alpha
    # has no effect)
    mu_s: 0.546                   # N
    alpha: 0.0                    # s/m
    lambda: 5.0                   # 002
    ramp_width: 0.0025            # m, 2.5 mm (002)
    reference_length: 0.076       # m, F_n(76 mm) = 1 (the normalisation of the fit above)
    karnopp_coulomb: 0.546        # N, C = mu_c (the same fit)
    karnopp_viscous: 22.05        # N s/m, B = sigma2 (the same fit)
    contact_mode: detected        # entry = contact onset before the first puncture (cutting_estimator)
    entry_position: 0.0           # m, until the entry is detected
    tissue_thickness: 0.12        # m, the specimen's thickness (measured)
    velocity_source: fast         # the needle velocity: the tissue state supplies the tissue's
    bristle_drive: displacement   # bristles follow the encoder displacement
    displacement_deadband: 2.5e-7 # m, one insertion-encoder count (2 mm lead / 8000 counts)
    tissue_stiffness: 300.0       # N/m (simulator preset, see above)
    tissue_damping: 60.0          # N s/m (simulator preset, see above)
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # kg, 44.058 g needle A + holder, weighed (002)
    entry_position: 0.0           # m, the tip at the liver surface at insertion position 0
