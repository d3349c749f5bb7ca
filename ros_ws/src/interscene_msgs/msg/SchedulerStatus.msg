# What the scheduler is doing, published on every change and at 2 Hz.

string STATE_IDLE = "idle"
string STATE_PLANNING = "planning"
string STATE_EXECUTING = "executing"
string STATE_RECOVERING = "recovering"
string STATE_SUCCEEDED = "succeeded"
string STATE_FAILED = "failed"
string STATE_CANCELED = "canceled"

std_msgs/Header header              # stamp = simulation time
string instruction_id
string state                        # one of the STATE_* constants
uint32 step_index                   # 0-based index of the current step in the expanded step list
uint32 step_count                   # number of steps after expansion (follow steps inserted)
InstructionStep current_step
string active_skill                 # skill whose policy publishes PD targets now; empty if none
uint16 error_code                   # 0 = none; see ExecuteInstruction.action for the codes
string reason                       # human-readable explanation of the state (always set on failure)
uint32 sim_resets                   # CharacterState.resets of the newest state the scheduler has taken in
