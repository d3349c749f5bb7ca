# The goal of one skill's policy, published by the scheduler when a step starts or is re-planned.
#
# Every policy node listens to the same topic and keeps the newest goal whose `skill` is its own; it
# uses that goal while it is active. The topic is reliable + transient local (depth 10), so a policy
# node that (re)starts receives the current goals.
#
# Frames and units: world frame ("world": origin on the floor at the room centre, +z up), m, s.
# Object geometry (bounding box, facing) is not repeated here: look `object_name` up in the latched
# SceneDescription.

std_msgs/Header header              # stamp = simulation time of publication; frame_id = "world"
uint64 goal_id                      # grows with every goal the scheduler publishes; PDTargets computed with
                                    # this goal carry it (gated lockstep steps on the granted goal's targets)
string instruction_id               # the instruction this goal serves (SchedulerStatus.instruction_id)
uint32 step_index                   # index of the step in the expanded step list
string skill                        # the policy this goal is for: "sit", "follow", "getup", ...
string object_name                  # target scene object (sit / lie / getup); empty otherwise
bool has_target
geometry_msgs/Point target          # root (pelvis) target, world frame, m: sit / lie target, standing point
                                    # of a getup, end of a followed path (z = 0 there)
nav_msgs/Path path                  # follow: the timed root path; poses in "world" (z = 0, orientation =
                                    # heading about +z), pose header stamps = time offsets (s) from
                                    # path_start_time; empty for skills that follow no path
float64 path_start_time             # simulation time (s) at which the path's first pose is due
