"""Names of the topics, services and frames of the InterScene node graph, defined once.

Plain strings (no ROS import) so that nodes, the recorder, bag readers and tests agree.
Frames: "world" (origin at the room centre on the floor, +z up); one TF frame per body, named after it.
"""

NAMESPACE = "/interscene"

CHARACTER_STATE = f"{NAMESPACE}/character_state"   # interscene_msgs/CharacterState, 30 Hz
PD_TARGETS = f"{NAMESPACE}/pd_targets"             # interscene_msgs/PDTargets
SIM_STATUS = f"{NAMESPACE}/sim_status"             # interscene_msgs/SimStatus, 2 Hz + on change
SCENE = f"{NAMESPACE}/scene"                       # interscene_msgs/SceneDescription, latched
SCENE_MARKERS = f"{NAMESPACE}/scene_markers"       # visualization_msgs/MarkerArray, latched
SCHEDULER_STATUS = f"{NAMESPACE}/scheduler_status" # interscene_msgs/SchedulerStatus
INSTRUCTION = f"{NAMESPACE}/instruction"           # interscene_msgs/Instruction (queued while one runs)
POLICY_GOAL = f"{NAMESPACE}/policy_goal"           # interscene_msgs/PolicyGoal, reliable, transient local, depth 10
PLANNED_PATH = f"{NAMESPACE}/planned_path"         # nav_msgs/Path, latched: the last planned path
JOINT_STATES = "/joint_states"                     # sensor_msgs/JointState, 30 Hz
TF = "/tf"                                         # tf2_msgs/TFMessage, 30 Hz
CLOCK = "/clock"                                   # rosgraph_msgs/Clock, every control step

SIM_RESET = f"{NAMESPACE}/sim/reset"               # interscene_msgs/srv/ResetSim
SIM_PAUSE = f"{NAMESPACE}/sim/pause"               # std_srvs/srv/SetBool (true = pause)
SIM_STEP = f"{NAMESPACE}/sim/step"                 # interscene_msgs/srv/StepSim
SIM_STEP_GRANT = f"{NAMESPACE}/sim/step_grant"     # interscene_msgs/StepGrant (gated lockstep), reliable, depth 1
PLAN_PATH = f"{NAMESPACE}/plan_path"               # interscene_msgs/srv/PlanPath
EXECUTE_INSTRUCTION = f"{NAMESPACE}/execute"       # interscene_msgs/action/ExecuteInstruction

SCHEDULER_NODE = "interscene_scheduler"
POLICY_NODE_PREFIX = "interscene_policy_"          # + skill: one lifecycle policy node per skill

WORLD_FRAME = "world"

# Topics that are published once and latched (transient local durability); recorders must match it.
LATCHED_TOPICS = (SCENE, SCENE_MARKERS, PLANNED_PATH)


def policy_node_name(skill: str) -> str:
    """Name of the policy node of ``skill``; its lifecycle services are /<name>/get_state and
    /<name>/change_state."""
    return POLICY_NODE_PREFIX + skill
