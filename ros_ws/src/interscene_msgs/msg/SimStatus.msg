# Health of the simulator, published at 2 Hz and on every change of state.

string STATE_RUNNING = "running"    # PD targets arriving in time
string STATE_HOLDING = "holding"    # no valid target within the timeout: holding the last valid pose
string STATE_PAUSED = "paused"

std_msgs/Header header              # stamp = simulation time
string state                        # one of the STATE_* constants
string mode                         # "realtime" or "lockstep"
bool gated                          # lockstep waits for the scheduler's StepGrant of each step
float64 sim_time                    # s
uint64 step                         # control steps since the last reset
float64 seconds_since_target        # simulation seconds since the last valid PD target
uint64 targets_accepted
uint64 targets_rejected
string last_rejection               # reason of the most recent rejected PD target; empty if none
uint32 state_subscribers            # subscriptions matched to the CharacterState publisher
uint32 stream_subscribers           # fewest subscriptions matched to any of /joint_states, /tf, /clock
uint32 target_publishers            # publishers matched to the PD target subscription
string message                      # human-readable summary of the state
