# A whole robot clip at a fixed rate: kinematically mapped, or stable after dynamic mapping.
uint8 SUPPORT_FLIGHT=0
uint8 SUPPORT_LEFT=1
uint8 SUPPORT_RIGHT=2
uint8 SUPPORT_DOUBLE=3
std_msgs/Header header
string clip_id
string robot
float64 rate_hz
# Joint names and per-frame positions (rad); points[i].time_from_start = i / rate_hz.
trajectory_msgs/JointTrajectory joints
# Per frame: floating-base (pelvis) pose and sole-centre poses, world frame.
geometry_msgs/Pose[] pelvis
geometry_msgs/Pose[] left_foot
geometry_msgs/Pose[] right_foot
uint8[] support
Footprint[] footprints
# Desired ZMP (z = ground height) and how it was made ("projection", "nakaoka", ...).
geometry_msgs/Point[] zmp_desired
string zmp_method
# Scaled actor pelvis (paper Eqs. 3-5); empty if not known.
geometry_msgs/Point[] actor_pelvis_scaled
# Filled by the dynamic mapping; empty before it.
geometry_msgs/Point[] com
# The pendulum CoM the dynamic mapping aimed at (Eqs. 7-12): where com differs from it, the legs
# could not carry the pelvis there. Empty before the dynamic mapping.
geometry_msgs/Point[] com_desired
geometry_msgs/Point[] zmp_planned
