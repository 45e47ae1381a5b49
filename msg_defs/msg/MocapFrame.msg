# One frame of captured human motion: named 3D points (markers or skeleton joint centres).
# header.stamp: capture time (sim time on replay); header.frame_id: world frame ("world").
std_msgs/Header header
string clip_id
uint32 frame_index
# "markers" (surface markers, C3D) or "joints" (skeleton joint centres, BVH, ASF/AMC)
string kind
string[] point_names
# Metres, REP-103 (z up). NaN where a point was not seen in this frame.
geometry_msgs/Point[] points
# Optional force plates; empty when the recording has none.
ForcePlate[] plates
# Net centre of pressure of all plates (= ZMP on flat ground); NaN when none is loaded or no plates.
geometry_msgs/Point net_center_of_pressure
