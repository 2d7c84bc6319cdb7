# Simulation ground truth for one wrench sample (robot_sim only).
# Axial quantities are along the insertion axis +s. Noise-free force.z equals
# interaction_force + inertial_force before the sensor model adds bias, noise and quantization.

# stamp = the wrench sample's stamp
std_msgs/Header header

# Tip depth beyond the tissue surface [m]; negative outside the tissue.
float64 tip_depth

# Needle (carriage) insertion velocity [m/s].
float64 needle_velocity

# Needle acceleration [m/s^2].
float64 needle_acceleration

# Tissue velocity at the contact [m/s] (friction-weighted mean over the contact).
float64 tissue_velocity

# Needle-tissue relative velocity [m/s] = needle_velocity - tissue_velocity.
float64 relative_velocity

# Shaft length in contact with tissue [m].
float64 contact_length

# Friction along the shaft [N]; the sign of the motion it resists.
float64 friction_force

# Tip cutting force [N] (>= 0; only while the tip advances into uncut tissue).
float64 cutting_force

# Surface or layer deformation force before rupture [N].
float64 puncture_force

# friction_force + cutting_force + puncture_force [N].
float64 interaction_force

# m*a of the needle assembly [N].
float64 inertial_force

# Phase (needle_msgs/CuttingForce PHASE_* constants).
uint8 phase

# Deepest tip depth cut so far [m].
float64 max_depth

# Index of the tissue layer the tip is in (0 = outside, 1 = first layer, ...).
uint8 layer

# True when the F/T sensor saturated on this sample (force.z clipped to the calibrated range).
bool saturated

# --- a spinning needle (fields added after saturated; bags recorded before end at saturated)
# Friction along the shaft's circumference [N]: the tangential part of the vector bristle's
# friction, the sign of the spin it resists (0 without spin).
float64 tangential_friction_force

# Friction torque about the needle axis [N m] = needle radius * tangential_friction_force;
# noise-free torque.z of the wrench (the symmetric tip carries no torque).
float64 friction_torque

# Needle spin rate about its axis [rad/s] (the needle_rotation joint's true velocity).
float64 needle_spin_rate
