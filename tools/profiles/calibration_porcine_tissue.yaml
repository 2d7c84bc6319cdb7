# Waypoints of the calibration recording bags/calibration_porcine_tissue (tools/make_reference_bags.py):
# needle_insertion joint values [m] (the tissue surface at 0) at times [s], PCHIP-interpolated
# (at rest at every turn). The needle starts in a track pierced to 75 mm (a calibration needs
# no cutting), then strokes between 35 and 65 mm at 2.5, 5 and 10 mm/s (the demo's 5 mm/s among
# them), each turn a reversal from rest as in the demo.
time:      [0.0,   1.0,   9.0,   21.0,  33.0,  39.0,  45.0,  48.0,  51.0,  54.0,  60.0,  61.0]
insertion: [0.075, 0.075, 0.035, 0.065, 0.035, 0.065, 0.035, 0.065, 0.035, 0.065, 0.035, 0.035]
