# One force plate's reading at a mocap frame, lab frame (z up), SI units.
# force/moment: ground reaction on the body at the plate origin.
string name
geometry_msgs/Vector3 force
geometry_msgs/Vector3 moment
# Centre of pressure on the plate surface; NaN while unloaded.
geometry_msgs/Point center_of_pressure
bool loaded
