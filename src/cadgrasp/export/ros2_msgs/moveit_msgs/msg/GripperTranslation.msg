# moveit_msgs/msg/GripperTranslation: a straight move of the end-effector (approach or retreat),
# as the public MoveIt message specification gives it.

geometry_msgs/Vector3Stamped direction

# metres
float32 desired_distance

# metres: shorter than this and the grasp is not attempted
float32 min_distance
