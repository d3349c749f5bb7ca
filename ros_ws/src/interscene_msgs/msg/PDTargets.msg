# Joint position targets for the character's PD controllers (MuJoCo position actuators with damping).
#
# Units: rad. Order: the 28 DoF of CharacterState (abdomen_x/y/z ... left_ankle_x/y/z).
# The simulator rejects a message whose positions are not 28 finite numbers (with a logged reason on its
# status topic) and clamps accepted targets to the joint ranges.

std_msgs/Header header          # stamp = simulation time of the state this answers; frame_id unused
uint64 state_step               # CharacterState.step these targets were computed from (lockstep pairing)
string source                   # producer, e.g. the skill name "sit" or "stand"
uint64 goal_id                  # PolicyGoal.goal_id of the goal these targets were computed with; 0: none
float64[] positions             # 28 PD targets, rad
