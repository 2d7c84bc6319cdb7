# Needle A: 18 GA needle (Cook) + holder, for the cutting estimator (F_int = force.z - m*a).
# Mass 44.058 g measured in Asadian, Patel, Kermani 2013 (paper 002, section "Friction
# Identification Using an Artificial Phantom": "The mass values for the 18 and 22 GA needles were
# measured to be 44.058 and 13.128 g"); see design/math.md, Conventions.
# Use: ros2 run needle_force_estimator cutting_estimator --ros-args --params-file needle_a.yaml
/**/cutting_estimator:
  ros__parameters:
    mass: 0.044058  # [kg] = 44.058 g
