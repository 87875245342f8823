# moveit_msgs/msg/Grasp, field for field as the public MoveIt message specification gives it.
# One way for an end-effector to take an object: hand postures, where the end-effector's parent
# link goes, how good the grasp is, and the straight moves before and after it.

string id

# Hand joints before the grasp (positions used).
trajectory_msgs/JointTrajectory pre_grasp_posture

# Hand joints at the grasp (positions and efforts used).
trajectory_msgs/JointTrajectory grasp_posture

# Pose of the end-effector's parent link at the grasp.
geometry_msgs/PoseStamped grasp_pose

float64 grasp_quality

GripperTranslation pre_grasp_approach
GripperTranslation post_grasp_retreat
GripperTranslation post_place_retreat

# <= 0 disables the limit.
float32 max_contact_force

string[] allowed_touch_objects
