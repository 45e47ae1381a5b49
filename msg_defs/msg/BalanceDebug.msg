# Balance-controller state for one control tick (paper Sec. V).
std_msgs/Header header
uint32 frame_index
geometry_msgs/Point zmp_desired
geometry_msgs/Point zmp_measured
# Signed distance of the measured ZMP to the support polygon edge (m, positive inside).
float64 zmp_margin
geometry_msgs/Vector3 pelvis_desired
geometry_msgs/Vector3 pelvis_measured
geometry_msgs/Vector3 pelvis_error
# Eq. 13 pelvis offset (x, y) from the pelvis-ZMP controller.
geometry_msgs/Vector3 pelvis_zmp_term
# Eq. 14 roll/pitch correction (x = roll, y = pitch), rad.
geometry_msgs/Vector3 orientation_term
# Foot-landing impedance: sole height offsets (m).
float64 left_foot_impedance_dz
float64 right_foot_impedance_dz
bool pelvis_zmp_enabled
bool orientation_enabled
bool foot_impedance_enabled
# Extensions (not in the paper; off by default, step_adjust and swing_guard on in the walk
# preset): the step_adjust footprint offsets (x, y in m; z unused), the swing_guard
# swing-sole raise (m) and the swing_clearance raise (m: the planned swing sole's lowest corner
# brought up to the floor), per foot.
geometry_msgs/Vector3 left_step_adjust_offset
geometry_msgs/Vector3 right_step_adjust_offset
float64 left_swing_guard_raise
float64 right_swing_guard_raise
float64 left_swing_clearance_raise
float64 right_swing_clearance_raise
bool step_adjust_enabled
bool swing_guard_enabled
bool swing_clearance_enabled
