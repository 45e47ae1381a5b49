# Robot-bridge status: simulation time and fall detection.
std_msgs/Header header
uint64 tick
float64 sim_time_s
float64 real_time_factor
bool fell
string fall_reason
bool left_foot_contact
bool right_foot_contact
# Signed distance (m) of the measured ZMP to the support polygon of the loaded soles, at the
# simulator's sole poses (positive inside); NaN when no foot is loaded.
float64 zmp_margin_m
# The clip (RobotMotion.clip_id) the simulator was last reset to; empty before any. A controller
# answers only the ticks of its own clip: a state published before the reset carries tick 0 too.
string clip_id
