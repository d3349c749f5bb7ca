# An instruction for the scheduler: either a list of steps or a short text that is parsed into steps
# (e.g. "sit on chair_1, then lie on sofa_1"). When both are given, steps win and text is only logged.

std_msgs/Header header
string id                           # caller-chosen id, echoed in SchedulerStatus; empty = assigned
InstructionStep[] steps
string text
