# The loaded scene, published latched (transient local) by the simulator.
#
# Frames and units: world frame (origin at the room centre on the floor, +z up), m, rad.

std_msgs/Header header
string name
string source_file                  # path or bundled name the scene was loaded from
float64 room_size_x                 # m, extent along world x; the room spans [-x/2, x/2]
float64 room_size_y                 # m
SceneObject[] objects
geometry_msgs/Pose2D character_start  # start root x, y (m) and yaw (rad) when it starts standing
string start_on_object              # the object the character starts on (seated or lying); "" = standing
string start_on_posture             # "sit" or "lie" with start_on_object; "" = standing
string[] plan_names                 # named plans of the scene file
