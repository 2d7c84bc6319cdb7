# 002 (Asadian, Patel, Kermani 2013) case 2 of Table 1:
#   needle B (22 GA) + tissue A, f_in = 0.08 Hz, d_in = 25 mm.
# Model III-B, means of Table 4 (Model III-B), converted to SI (paper units in comments).
# Identification set-up: the needle passes through a 76 mm Gellan gum phantom, the
# tip outside it, so the contact length is fixed and F_n(76 mm) = 1.
# Other models of this case: paper_case2_model_ii.yaml, paper_case2_model_i.yaml.
# Gellan gum barely moves with the needle (002: the phantoms were stiff; 001's slow observer was
# tuned only for the soft gelatin and liver), so the model is driven by the needle velocity from a
# faster observer than 001's [40, 400] (whose ~0.1 s lag a1/a2 shows in the friction loops):
# critically damped a1 = 100 (lag 40 ms).
/**/velocity_observer:
  ros__parameters:
    fast_gains: [100.0, 2500.0]

/**/friction_estimator:
  ros__parameters:
    model: III-B
    sigma0: 559.0   # 0.559 N/mm
    sigma1: 255.0   # 0.255 N s/mm
    sigma2: 12.0   # 0.012 N s/mm (printed "N s"; with F_n = 1 N it is N s/mm, math.md)
    mu_s: 0.45   # N
    mu_c: 0.018   # N
    alpha: 74.0   # 0.074 s/mm
    lambda: 5.0   # paper: 5 was best for case 1 (Fig. 6a); not reported for the other cases
    ramp_width: 0.0025   # w = 2.5 mm (002 sensitivity study)
    reference_length: 0.076   # L_id = 76 mm phantom thickness: F_n(L_id) = 1
    karnopp_coulomb: 0.018   # not tabulated in 002: C = mu_c (sliding asymptote)
    karnopp_viscous: 12.0   # not tabulated in 002: B = sigma2
    contact_mode: fixed
    contact_length: 0.076   # 76 mm phantom, needle through it
    entry_position: 0.0
    tissue_thickness: 0.076
    velocity_source: fast
    bristle_drive: velocity   # 002: the bristle state integrates the velocity estimate
