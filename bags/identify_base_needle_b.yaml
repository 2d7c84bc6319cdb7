# BASE for identify with the suite's estimator on the reference identification bags, needle B
# (13.128 g, 22 GA, 002): what a user knows before identifying (the needle mass, the contact geometry: the
# tip beyond the far face of a 76 mm slab whose surface is at insertion position 0, the
# observer); the suite's model is the default. identify then fits Model
# III-B's friction values and the tissue state's stiffness and damping; the presets
# $CFG/gellan_*_needle_b.yaml were written so (the command is in each).
/**/cutting_estimator:
  ros__parameters:
    mass: 0.013128
    puncture_step: 0.1          # N: the surface's rupture also as a one-sample step (cutting.py)
/**/velocity_observer:
  ros__parameters:
    fast_gains: [100.0, 2500.0]   # critically damped a1 = 100: 40 ms lag (Gellan barely moves)
    offline_velocity: zero_lag    # process_bag: forward-backward needle velocity (no lag)
/**/friction_estimator:
  ros__parameters:
    contact_mode: tracked
    entry_position: 0.0        # tissue surface at insertion position 0
    tissue_thickness: 0.076    # 76 mm slab (002)
    ramp_width: 0.0025         # w = 2.5 mm (002)
    reference_length: 0.076    # L_id: F_n(L_id) = 1
