# Outcome of one executed instruction step.

InstructionStep step
bool success
float64 duration                    # s of simulation time the step took
float64 final_error                 # m, root distance to the step's target at the end (NaN if none)
uint16 error_code                   # 0 = none; see ExecuteInstruction.action
string reason
