# The physical values alone, the rest the suite's defaults: what a user who knows the friction
# of the porcine tissue (the values of paper_porcine_tissue.yaml: 004 Table II, Model III-B, in
# SI), the needle mass and the contact geometry writes, and nothing else. No tissue state and
# no estimator option: the defaults choose between the papers' model and the rigid tissue's from
# the data (insert_porcine_firm scores it; benchmarks/accuracy.py).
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
    contact_mode: detected       # a fresh insertion through the surface at 0
    entry_position: 0.0
    tissue_thickness: 0.12
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058                # 44.058 g needle A + holder (002)
    entry_position: 0.0
