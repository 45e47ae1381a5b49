# One stance of one foot: flat on the ground from start_frame to end_frame (inclusive).
uint8 LEFT=1
uint8 RIGHT=2
uint8 foot
uint32 start_frame
uint32 end_frame
# Sole centre (m) and heading (rad) in the world frame.
geometry_msgs/Point position
float64 yaw
