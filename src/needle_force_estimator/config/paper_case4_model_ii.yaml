# 002 (Asadian, Patel, Kermani 2013) case 4 of Table 1:
#   needle B (22 GA) + tissue B, f_in = 0.05 Hz, d_in = 45 mm.
# Model II, means of Table 3 (Model II), converted to SI (paper units in comments).
# Identification set-up: the needle passes through a 76 mm Gellan gum phantom, the
# tip outside it, so the contact length is fixed and F_n(76 mm) = 1.
# Gellan gum barely moves with the needle (002: the phantoms were stiff; 001's slow observer was
# tuned only for the soft gelatin and liver), so the model is driven by the needle velocity from a
# faster observer than 001's [40, 400] (whose ~0.1 s lag a1/a2 shows in the friction loops):
# critically damped a1 = 100 (lag 40 ms).
/**/velocity_observer:
  ros__parameters:
    fast_gains: [100.0, 2500.0]

/**/friction_estimator:
  ros__parameters:
    model: II
    sigma0: 813.0   # 0.813 N/mm
    sigma1: 312.0   # 0.312 N s/mm
    sigma2: 31.0   # 0.031 N s/mm (printed "N s"; with F_n = 1 N it is N s/mm, math.md)
    mu_s: 0.633   # N
    mu_c: 0.05   # N
    alpha: 74.0   # 0.074 s/mm
    karnopp_coulomb: 0.05   # not tabulated in 002: C = mu_c (sliding asymptote)
    karnopp_viscous: 31.0   # not tabulated in 002: B = sigma2
    contact_mode: fixed
    contact_length: 0.076   # 76 mm phantom, needle through it
    entry_position: 0.0
    tissue_thickness: 0.076
    velocity_source: fast
    bristle_drive: velocity   # 002: the bristle state integrates the velocity estimate
