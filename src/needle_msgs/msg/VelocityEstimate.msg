# Fast/slow high-gain observer output for one joint sample (001 eq. 1-3).
# All quantities are along the insertion axis +s (from the needle base toward the tip).

# stamp = the joint sample's stamp; frame_id copied from the joint state
std_msgs/Header header

# Name of the observed joint (the observer's `joint` parameter).
string joint

# Insertion position [m]: the joint position divided by joint_scale k.
float64 position

# Fast observer estimate v_f [m/s]: the needle velocity (gains fast_gains).
float64 velocity_fast

# Slow observer estimate v_s [m/s]: the needle-tissue relative velocity (gains slow_gains).
float64 velocity_slow

# Needle acceleration estimate [m/s^2] used for the inertial term m*a.
float64 acceleration

# True on the first sample after the observer was (re)initialised (start, gap, clock jump).
bool reset
