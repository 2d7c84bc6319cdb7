# Tip cutting force estimate for one wrench sample: F_int = force.z - m*a, F_c = F_int - F_f (math.md).

uint8 PHASE_OUTSIDE=0
uint8 PHASE_DEFORMING=1
uint8 PHASE_CUTTING=2
uint8 PHASE_SLIDING=3
uint8 PHASE_RETRACTING=4
uint8 PHASE_STOPPED=5

# stamp = the wrench sample's stamp
std_msgs/Header header

# Tip cutting force F_c [N]: interaction_force - friction_force.
float64 cutting_force

# Needle-tissue interaction force F_int [N]: the measured axial force minus the inertial force.
float64 interaction_force

# Inertial force m*a [N] of the needle assembly.
float64 inertial_force

# Friction force F_f [N] used (interpolated to the wrench stamp).
float64 friction_force

# Phase of the insertion: one of the PHASE_* constants above.
uint8 phase

# Estimated tip depth beyond the tissue surface [m]; negative outside.
float64 tip_depth

# Deepest tip depth reached so far [m] (tissue beyond it is uncut).
float64 max_depth

# True on the sample at which a puncture (force rise then drop) was detected.
bool puncture_detected

# Number of punctures detected since start.
uint32 puncture_count

# Insertion position [m] at which the first puncture was detected (the tissue entry used by the
# friction estimator's "detected" contact mode); NaN until a puncture is detected.
float64 entry_position

# Age of the newest velocity/friction estimate used, relative to the wrench stamp [s]
# (positive when the estimate is older than the wrench sample).
float64 estimate_age

# True when no estimate within the allowed age was available (friction/inertia held).
bool estimate_stale

# 1-sigma of friction_force [N]: the tissue hypotheses' spread plus the model-error floor
# (0 out of contact).
float64 friction_force_std

# 1-sigma of cutting_force [N]: friction_force_std with the learnt noise of the interaction
# force (force.z - m*a) added in quadrature.
float64 cutting_force_std
