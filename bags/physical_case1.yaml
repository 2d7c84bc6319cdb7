# The physical values alone, the rest the suite's defaults: what a user who knows the friction
# of the tissue (here 002's case 1, Table 4, Model III-B, in SI) and nothing else writes.
# No tissue state and no estimator option: the defaults choose between the papers' model and
# the rigid tissue's from the data (identification_rigid scores it; benchmarks/accuracy.py).
/**/friction_estimator:
  ros__parameters:
    model: III-B
    sigma0: 1203.0   # 1.203 N/mm
    sigma1: 374.0   # 0.374 N s/mm
    sigma2: 14.0   # 0.014 N s/mm
    mu_s: 0.788   # N
    mu_c: 0.033   # N
    alpha: 88.0   # 0.088 s/mm
    lambda: 5.0
    ramp_width: 0.0025   # 2.5 mm
    reference_length: 0.076   # 76 mm
    contact_mode: fixed
    contact_length: 0.076   # the needle through the 76 mm slab
    entry_position: 0.0
    tissue_thickness: 0.076
