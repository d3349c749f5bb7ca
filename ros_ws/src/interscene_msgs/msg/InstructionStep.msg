# One step of an instruction: an action, optionally applied to a scene object or to a point / path.
#
# Frames and units: waypoints are in the world frame (m, z ignored: paths are planar).

string ACTION_SIT = "sit"
string ACTION_GETUP = "getup"
string ACTION_LIE = "lie"
string ACTION_WALK_TO = "walk_to"
string ACTION_FOLLOW = "follow"
string ACTION_WAIT = "wait"

string action                       # one of the ACTION_* constants
string target                       # scene object name (sit / getup / lie); empty otherwise
geometry_msgs/Point[] waypoints     # walk_to: one goal point; follow: a user path; empty otherwise
float64 duration                    # wait: seconds to hold the standing pose; 0 = the action's default
