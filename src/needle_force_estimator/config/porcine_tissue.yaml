# The suite's estimator for porcine tissue (004, Khadem et al. 2016: needle_robot_sim's
# porcine_tissue preset, the demo's) with needle A (18 GA): Model III-B friction values and the
# tissue state (its structure chosen by the fit: dragged along the contact) identified from the
# encoders, the wrench and the weighed needle mass only, on the calibration recording
# bags/calibration_porcine_tissue (strokes in a pierced track, no cutting); BASE holds the mass
# and the contact geometry:
#   ros2 run needle_force_estimator identify bags/calibration_porcine_tissue \
#       --params-file bags/identify_base_porcine_tissue.yaml --output porcine_tissue.yaml \
#       --report report --model III-B --no-cycles --starts 3
# (the papers' estimator with 004's published values: paper_porcine_tissue.yaml)
# Written by identify from calibration_porcine_tissue
# (BASE identify_base_porcine_tissue.yaml); friction_estimator: Model III-B; observer kept.
# friction_estimator_<model> sections: the other fitted models, for a node run as
#   --ros-args -r __node:=friction_estimator_model_ii --params-file THIS.yaml
/**/cutting_estimator:
  ros__parameters:
    entry_position: 0.0
    mass: 0.044058
    puncture_step: 0.1
/**/friction_estimator:
  ros__parameters:
    contact_mode: detected
    entry_position: 0.0
    model: III-B
    ramp_width: 0.0025
    reference_length: 0.076
    tissue_thickness: 0.12
    sigma0: 2461.936524974496
    sigma1: 275.1771188295104
    sigma2: 19.650893754805256
    mu_s: 1.1072706903488354
    mu_c: 0.5354366019013237
    alpha: 130.4732013514374
    lambda: 0.5000000000000001
    karnopp_coulomb: 0.033
    karnopp_viscous: 14.0
    contact_length: 0.076
    velocity_source: fast
    bristle_drive: displacement
    tissue: kelvin_voigt
    tissue_stiffness: 506.9169368894282
    tissue_damping: 435.2727651284742
    displacement_deadband: -1.0
    damping_rate: velocity
    velocity_filter: 0.002
    tissue_engagement: contact
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
/**/friction_estimator_model_iii_b:
  ros__parameters:
    model: III-B
    sigma0: 2461.936524974496
    sigma1: 275.1771188295104
    sigma2: 19.650893754805256
    mu_s: 1.1072706903488354
    mu_c: 0.5354366019013237
    alpha: 130.4732013514374
    lambda: 0.5000000000000001
    ramp_width: 0.0025
    reference_length: 0.076
    karnopp_coulomb: 0.033
    karnopp_viscous: 14.0
    contact_mode: detected
    contact_length: 0.076
    entry_position: 0.0
    tissue_thickness: 0.12
    velocity_source: fast
    bristle_drive: displacement
    tissue: kelvin_voigt
    tissue_stiffness: 506.9169368894282
    tissue_damping: 435.2727651284742
    displacement_deadband: -1.0
    damping_rate: velocity
    velocity_filter: 0.002
    tissue_engagement: contact
/**/needle_pipeline:
  ros__parameters:
    observer.joint: needle_insertion
    friction.contact_mode: detected
    friction.entry_position: 0.0
    friction.model: III-B
    friction.ramp_width: 0.0025
    friction.reference_length: 0.076
    friction.tissue_thickness: 0.12
    friction.sigma0: 2461.936524974496
    friction.sigma1: 275.1771188295104
    friction.sigma2: 19.650893754805256
    friction.mu_s: 1.1072706903488354
    friction.mu_c: 0.5354366019013237
    friction.alpha: 130.4732013514374
    friction.lambda: 0.5000000000000001
    friction.karnopp_coulomb: 0.033
    friction.karnopp_viscous: 14.0
    friction.contact_length: 0.076
    friction.velocity_source: fast
    friction.bristle_drive: displacement
    friction.tissue: kelvin_voigt
    friction.tissue_stiffness: 506.9169368894282
    friction.tissue_damping: 435.2727651284742
    friction.displacement_deadband: -1.0
    friction.damping_rate: velocity
    friction.velocity_filter: 0.002
    friction.tissue_engagement: contact
    cutting.entry_position: 0.0
    cutting.mass: 0.044058
    cutting.puncture_step: 0.1
