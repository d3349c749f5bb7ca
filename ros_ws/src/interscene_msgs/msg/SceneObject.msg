# One piece of furniture or obstacle of a scene.
#
# Frames and units: world frame, m. The object frame has its origin on the floor at the footprint centre,
# +z up and +x the facing direction (the way a seated person faces). Yaw is about +z, rad.

string name                         # unique id within the scene, e.g. "chair_1"
string category                     # chair, stool, sofa, bed, table, box
string asset                        # asset id as written in the scene file, e.g. "primitive"
bool interactable                   # true if sit / lie actions may target it
geometry_msgs/Pose2D pose           # x, y (m) and theta = yaw (rad) of the object frame
geometry_msgs/Vector3 size          # bounding-box extent along object x, y, z, m
geometry_msgs/Point[8] bbox_corners # bounding-box corners, world frame
geometry_msgs/Vector3 facing        # unit facing direction in the world xy plane (z = 0)
bool has_sit_target
geometry_msgs/Point sit_target      # root target for sitting, world frame
bool has_lie_target
geometry_msgs/Point lie_target      # root target for lying, world frame
geometry_msgs/Point[] footprint     # footprint polygon on the floor (z = 0), counter-clockwise
