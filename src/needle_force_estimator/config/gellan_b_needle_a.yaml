# The suite's estimator for Gellan gum phantom B with needle A (002 Table 1 case 3): Model III-B
# friction values and the tissue state's stiffness/damping identified (encoders, wrench and the
# needle mass only) from the reference bag identification_case3 (the suite's model, the default):
#   ros2 run needle_force_estimator identify bags/identification_case3 \
#       --params-file bags/identify_base_needle_a.yaml --output gellan_b_needle_a.yaml --report report \
#       --model III-B --no-cycles --starts 3
# (the papers' values for the papers' estimator: paper_case3.yaml)
# Written by identify from identification_case3
# (BASE identify_base_needle_a.yaml); friction_estimator: Model III-B; observer kept.
# friction_estimator_<model> sections: the other fitted models, for a node run as
#   --ros-args -r __node:=friction_estimator_model_ii --params-file THIS.yaml
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058
    puncture_step: 0.1
/**/friction_estimator:
  ros__parameters:
    contact_mode: tracked
    entry_position: 0.0
    ramp_width: 0.0025
    reference_length: 0.076
    tissue_thickness: 0.076
    model: III-B
    sigma0: 1600.2418933893516
    sigma1: 538.818182821569
    sigma2: 7.6571538721705386
    mu_s: 0.6711205060450655
    mu_c: 0.11073128950009058
    alpha: 153.49260065370302
    lambda: 0.5000000000000001
    karnopp_coulomb: 0.033
    karnopp_viscous: 14.0
    contact_length: 0.076
    velocity_source: fast
    bristle_drive: displacement
    tissue: kelvin_voigt
    tissue_stiffness: 315.05921475363556
    tissue_damping: 1079.5549272105297
    displacement_deadband: -1.0
    damping_rate: velocity
    velocity_filter: 0.002
    tissue_engagement: contact
/**/velocity_observer:
  ros__parameters:
    fast_gains:
    - 100.0
    - 2500.0
    offline_velocity: zero_lag
/**/friction_estimator_model_iii_b:
  ros__parameters:
    model: III-B
    sigma0: 1600.2418933893516
    sigma1: 538.818182821569
    sigma2: 7.6571538721705386
    mu_s: 0.6711205060450655
    mu_c: 0.11073128950009058
    alpha: 153.49260065370302
    lambda: 0.5000000000000001
    ramp_width: 0.0025
    reference_length: 0.076
    karnopp_coulomb: 0.033
    karnopp_viscous: 14.0
    contact_mode: tracked
    contact_length: 0.076
    entry_position: 0.0
    tissue_thickness: 0.076
    velocity_source: fast
    bristle_drive: displacement
    tissue: kelvin_voigt
    tissue_stiffness: 315.05921475363556
    tissue_damping: 1079.5549272105297
    displacement_deadband: -1.0
    damping_rate: velocity
    velocity_filter: 0.002
    tissue_engagement: contact
/**/needle_pipeline:
  ros__parameters:
    observer.fast_gains:
    - 100.0
    - 2500.0
    observer.offline_velocity: zero_lag
    friction.contact_mode: tracked
    friction.entry_position: 0.0
    friction.ramp_width: 0.0025
    friction.reference_length: 0.076
    friction.tissue_thickness: 0.076
    friction.model: III-B
    friction.sigma0: 1600.2418933893516
    friction.sigma1: 538.818182821569
    friction.sigma2: 7.6571538721705386
    friction.mu_s: 0.6711205060450655
    friction.mu_c: 0.11073128950009058
    friction.alpha: 153.49260065370302
    friction.lambda: 0.5000000000000001
    friction.karnopp_coulomb: 0.033
    friction.karnopp_viscous: 14.0
    friction.contact_length: 0.076
    friction.velocity_source: fast
    friction.bristle_drive: displacement
    friction.tissue: kelvin_voigt
    friction.tissue_stiffness: 315.05921475363556
    friction.tissue_damping: 1079.5549272105297
    friction.displacement_deadband: -1.0
    friction.damping_rate: velocity
    friction.velocity_filter: 0.002
    friction.tissue_engagement: contact
    cutting.mass: 0.044058
    cutting.puncture_step: 0.1
