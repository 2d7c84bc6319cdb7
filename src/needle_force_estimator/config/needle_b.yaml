# Needle B: 22 GA needle (Covidien) + holder, for the cutting estimator (F_int = force.z - m*a).
# Mass 13.128 g measured in Asadian, Patel, Kermani 2013 (paper 002, section "Friction
# Identification Using an Artificial Phantom": "The mass values for the 18 and 22 GA needles were
# measured to be 44.058 and 13.128 g"); see design/math.md, Conventions.
# Use: ros2 run needle_force_estimator cutting_estimator --ros-args --params-file needle_b.yaml
/**/cutting_estimator:
  ros__parameters:
    mass: 0.013128  # [kg] = 13.128 g
