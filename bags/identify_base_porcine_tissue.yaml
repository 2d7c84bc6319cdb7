# BASE for identify on porcine tissue (the demo's, needle_robot_sim's porcine_tissue preset) with
# needle A: what a user knows before identifying -- the weighed needle mass, the contact geometry
# (the tissue surface at insertion position 0, 120 mm specimen, the entry detected at run time),
# the load profile (002) and the observer. No friction or tissue values: identify fits Model
# III-B's and the tissue state's from bags/calibration_porcine_tissue; the preset
# $CFG/porcine_tissue.yaml was written so (the command is in it).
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
