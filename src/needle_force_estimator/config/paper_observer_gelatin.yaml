# Fast/slow high-gain velocity observers, 001 (Asadian, Patel, Kermani 2012).
# 5 % gelatin: a1s = 9 (001, discussion of Fig. 6); both observers critically damped (a2 = a1^2/4).
# Slow-vs-fast lag H at 0.1 Hz, T = 1 ms: see test_observer.py::test_paper_frequency_figures.
/**/velocity_observer:
  ros__parameters:
    joint: needle_insertion
    joint_scale: 1.0   # prismatic insertion joint, m per m
    fast_gains: [40.0, 400.0]   # p_f = [40, 400] (001)
    slow_gains: [9.0, 20.25]   # p_s = [a1s, a1s^2/4]
    epsilon: 1.0
    reset_gap: 0.05   # s: larger stamp gaps re-initialise the observers
    acceleration_cutoff: 20.0   # Hz, bandwidth of the acceleration estimate
/**/friction_estimator:
  ros__parameters:
    velocity_source: slow       # 001: the slow observer's velocity as the relative velocity
    bristle_drive: velocity     # 002: the bristle state integrates it
