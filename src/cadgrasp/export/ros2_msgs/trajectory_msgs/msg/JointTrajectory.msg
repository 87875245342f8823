# trajectory_msgs/msg/JointTrajectory, as the public ROS 2 common_interfaces specification gives it.

std_msgs/Header header
string[] joint_names
JointTrajectoryPoint[] points
