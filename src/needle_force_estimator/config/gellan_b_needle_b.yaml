# The suite's estimator for Gellan gum phantom B with needle B (002 Table 1 case 4): Model III-B
# friction values and the tissue state's stiffness/damping identified (encoders, wrench and the
# needle mass only) from the reference bag identification_case4 (the suite's model, the default):
#   ros2 run needle_force_estimator identify bags/identification_case4 \
#       --params-file bags/identify_base_needle_b.yaml --output gellan_b_needle_b.yaml --report report \
#       --model III-B --no-cycles --starts 3
# (the papers' values for the papers' estimator: paper_case4.yaml)
# Written by identify from identification_case4
# (BASE identify_base_needle_b.yaml); friction_estimator: Model III-B; observer kept.
# friction_estimator_<model> sections: the other fitted models, for a node run as
#   --ros-args -r __node:=friction_estimator_model_ii --params-file THIS.yaml
/**/cutting_estimator:
  ros__parameters:
    mass: 0.013128
    puncture_step: 0.1
/**/friction_estimator:
  ros__parameters:
    contact_mode: tracked
    entry_position: 0.0
    ramp_width: 0.0025
    reference_length: 0.076
    tissue_thickness: 0.076
    model: III-B
    sigma0: 778.8669422098303
    sigma1: 297.32863868250183
    sigma2: 28.325010075654408
    mu_s: 0.7322041935355835
    mu_c: 0.01081064559133086
    alpha: 65.91901359593768
    lambda: 0.5000000000000001
    karnopp_coulomb: 0.033
    karnopp_viscous: 14.0
    contact_length: 0.076
    velocity_source: fast
    bristle_drive: displacement
    tissue: kelvin_voigt
    tissue_stiffness: 295.15148408333647
    tissue_damping: 963.1463497206532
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
    sigma0: 778.8669422098303
    sigma1: 297.32863868250183
    sigma2: 28.325010075654408
    mu_s: 0.7322041935355835
    mu_c: 0.01081064559133086
    alpha: 65.91901359593768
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
    tissue_stiffness: 295.15148408333647
    tissue_damping: 963.1463497206532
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
    friction.sigma0: 778.8669422098303
    friction.sigma1: 297.32863868250183
    friction.sigma2: 28.325010075654408
    friction.mu_s: 0.7322041935355835
    friction.mu_c: 0.01081064559133086
    friction.alpha: 65.91901359593768
    friction.lambda: 0.5000000000000001
    friction.karnopp_coulomb: 0.033
    friction.karnopp_viscous: 14.0
    friction.contact_length: 0.076
    friction.velocity_source: fast
    friction.bristle_drive: displacement
    friction.tissue: kelvin_voigt
    friction.tissue_stiffness: 295.15148408333647
    friction.tissue_damping: 963.1463497206532
    friction.displacement_deadband: -1.0
    friction.damping_rate: velocity
    friction.velocity_filter: 0.002
    friction.tissue_engagement: contact
    cutting.mass: 0.013128
    cutting.puncture_step: 0.1
