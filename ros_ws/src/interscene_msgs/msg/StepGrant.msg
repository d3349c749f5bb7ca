# Gated lockstep (simulator option `gated`): permission to take the control step from one state.
#
# The scheduler sends it once it has evaluated CharacterState `step` and wants the simulation to go on.
# The simulator then steps with the PD targets that `skill`'s policy computed for that state with the
# goal `goal_id` (an active policy answers its latest state again when a new goal arrives). Right
# after a reset, and when `skill` differs from the previous grant's, it steps holding its current
# targets instead: the newly active policy never saw that state. A grant for any other step than the
# simulator's current one is ignored, so repeating a grant is harmless.

uint64 step                     # CharacterState.step this grant answers
string skill                    # the skill whose PD targets drive the step (PDTargets.source)
uint64 goal_id                  # PolicyGoal.goal_id the targets must carry; 0: any
