# Full state of the simulated character at one control step (published at the policy rate, 30 Hz).
#
# Frames and units: everything is in the world frame ("world": origin at the room centre on the floor,
# +z up), SI units (m, rad, m/s, rad/s). Quaternions in this message are w,x,y,z (MuJoCo order), NOT the
# x,y,z,w order of geometry_msgs. Arrays are flat, row-major, in the fixed orders below.
#
# Body order (15): pelvis, torso, head, right_upper_arm, right_lower_arm, right_hand, left_upper_arm,
#   left_lower_arm, left_hand, right_thigh, right_shin, right_foot, left_thigh, left_shin, left_foot.
# DoF order (28): abdomen_x/y/z, neck_x/y/z, right_shoulder_x/y/z, right_elbow, left_shoulder_x/y/z,
#   left_elbow, right_hip_x/y/z, right_knee, right_ankle_x/y/z, left_hip_x/y/z, left_knee,
#   left_ankle_x/y/z (hinge angles; a 3-DoF joint's x/y/z hinges are read as an exponential-map vector).

std_msgs/Header header          # stamp = simulation time; frame_id = "world"
uint64 step                     # control steps since the last reset
uint32 resets                   # simulator resets before this state (service or divergence); a change = a new timeline
string humanoid_fingerprint     # sha256 of the humanoid definition; consumers refuse a mismatch

float64[3] root_pos             # pelvis origin, m
float64[4] root_quat            # pelvis orientation, w,x,y,z
float64[3] root_lin_vel         # pelvis linear velocity, m/s, world frame
float64[3] root_ang_vel         # pelvis angular velocity, rad/s, world frame

float64[28] dof_pos             # rad, DoF order above
float64[28] dof_vel             # rad/s, DoF order above

float64[45] body_pos            # 15 x (x, y, z) body frame origins, m, body order above
float64[60] body_quat           # 15 x (w, x, y, z) body orientations, body order above
float64[45] body_lin_vel        # 15 x 3 linear velocities of the body frame origins, m/s, world frame
float64[45] body_ang_vel        # 15 x 3 angular velocities, rad/s, world frame
