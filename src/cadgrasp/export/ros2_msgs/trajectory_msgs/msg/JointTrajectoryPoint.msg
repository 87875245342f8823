# trajectory_msgs/msg/JointTrajectoryPoint, as the public ROS 2 common_interfaces specification
# gives it. Prismatic joints in metres (and N for effort), revolute ones in rad (and N*m).

float64[] positions
float64[] velocities
float64[] accelerations
float64[] effort
builtin_interfaces/Duration time_from_start
