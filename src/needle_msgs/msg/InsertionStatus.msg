# The insertion controller's state, published with every estimate it acts on (recorded in bags
# and drawn by rerun_view like the estimates; the action's feedback and result as a topic).

uint8 EVENT_NONE=0
uint8 EVENT_START=1
uint8 EVENT_STOP=2
uint8 EVENT_END=3

# stamp = the estimate's (CuttingForce) stamp
std_msgs/Header header
# True while a goal is being executed.
bool active
# EVENT_START on a goal's first sample, EVENT_STOP on the decision to stop, EVENT_END when the
# goal ended (the needle at rest after the stop, the wait for rest ran out, or preempted);
# EVENT_NONE otherwise.
uint8 event
# Insert.action's REASON_* of the stop (0 before any stop).
uint8 reason
# Commanded insertion velocity [m/s] sent to the robot.
float64 commanded_velocity
# Needle position [m] and velocity [m/s] (the velocity estimate), estimated tip depth [m].
float64 position
float64 velocity
float64 depth
# Estimated tip force [N]; punctures detected since the goal's start.
float64 tip_force
uint32 puncture_count
