# BASE for identify on the spinning calibration bags/calibration_porcine_spin: what
# identify_base_porcine_tissue.yaml holds (the weighed needle mass, the contact geometry, the load
# profile, the observer) and the needle's radius, which the spin and torque.z need: 18 GA needle
# A, outer diameter 1.27 mm (002) -> r = 0.635 mm. No friction or tissue values.
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058               # kg, 44.058 g needle A + holder, weighed (002)
    entry_position: 0.0          # m, the tip at the surface at insertion position 0
    puncture_step: 0.1           # N: the surface's rupture also as a one-sample step (cutting.py)
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
/**/friction_estimator:
  ros__parameters:
    model: III-B
    contact_mode: detected       # entry = contact onset before the first puncture
    entry_position: 0.0          # m, the surface (identify tracks the contact from here)
    tissue_thickness: 0.12       # m, the specimen's thickness (measured)
    ramp_width: 0.0025           # m, w = 2.5 mm (002)
    reference_length: 0.076      # m, F_n(76 mm) = 1 (002's normalisation)
    needle_radius: 0.000635      # m, 18 GA: 1.27 mm outer diameter (002 needle A) / 2
