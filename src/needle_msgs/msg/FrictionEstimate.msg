# Friction along the needle shaft from one velocity sample (002 Models I, II, III-A, III-B, Karnopp).
# Sign convention (math.md): friction has the sign of the motion it resists,
# positive while inserting, negative while retracting.

# stamp = the velocity sample's stamp
std_msgs/Header header

# Model that produced the estimate: "I", "II", "III-A", "III-B" or "karnopp".
string model

# Friction force F_f [N].
float64 force

# Mean bristle deflection z [m] (0 for the static models I and Karnopp).
float64 bristle_state

# Shaft length in contact with tissue L [m].
float64 contact_length

# Normalised normal load F_n(L) [-] (1 at the reference contact length).
float64 normal_load

# Needle-tissue relative velocity driving the model [m/s].
float64 relative_velocity

# 1-sigma of force [N]: the tissue hypotheses' spread about their weighted mean plus the
# model-error floor (model_error_floor); 0 out of contact.
float64 force_std

# Friction torque about the needle axis [N m] that the model predicts for a spinning needle:
# the tangential friction times the needle radius (needle_radius), with the sign of the spin
# it resists; 0 without spin (what torque.z of the wrench measures, the tip carrying none).
float64 friction_torque

# Tangential slip at the shaft surface, omega * r [m/s] (the rotation joint's encoder velocity
# times needle_radius); 0 without spin.
float64 spin_velocity
