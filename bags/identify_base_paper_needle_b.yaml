# BASE for identify with the papers' estimator (001, 002) on the reference identification bags with needle B (13.128 g, 22 GA, 002):
# what a user knows before identifying: the needle mass, the contact geometry (the tip beyond
# the far face of a 76 mm slab whose surface is at insertion position 0) and the observer.
#   ros2 run needle_force_estimator identify bags/identification_case1 \
#       --params-file bags/identify_base_paper_needle_a.yaml --output fitted.yaml --report report
/**/cutting_estimator:
  ros__parameters:
    mass: 0.013128
/**/velocity_observer:
  ros__parameters:
    fast_gains: [100.0, 2500.0]   # critically damped a1 = 100: 40 ms lag (Gellan barely moves)
/**/friction_estimator:
  ros__parameters:
    contact_mode: tracked
    entry_position: 0.0        # tissue surface at insertion position 0
    tissue_thickness: 0.076    # 76 mm slab (002)
    ramp_width: 0.0025         # w = 2.5 mm (002)
    reference_length: 0.076    # L_id: F_n(L_id) = 1
    velocity_source: slow      # the papers' estimator: 001's slow observer,
    bristle_drive: velocity    # the bristle state integrating it (002)
