# Announces a clip's start or end to the graph (latched: transient-local, reliable).
uint8 EVENT_START=0
uint8 EVENT_END=1
uint8 EVENT_RESET=2
std_msgs/Header header
uint8 event
string clip_id
string source_file
string terms
float64 frame_rate_hz
uint32 frame_count
float64 subject_mass_kg      # NaN if unknown
float64 subject_height_m     # NaN if unknown
bool has_force_plates
# Skeleton drawing: bone i connects point_names[bone_parent[i]] and point_names[bone_child[i]].
string[] point_names
uint32[] bone_parent
uint32[] bone_child
