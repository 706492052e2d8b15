# One control step of a simulated episode: the observation the policy saw,
# the action the simulator actually applied, and what followed.
# The layout of observation and next_observation is the task's observation
# layout (see dac_kuka_sim.layout); it has a fixed length per task.

# stamp: simulation time at the end of the step (the /clock the simulator
# publishes). frame_id: the world frame the poses are expressed in.
std_msgs/Header header

# Episode this step belongs to; unique per simulator node run, counting from 0.
uint64 episode_id

# 0-based index of this step within its episode.
uint32 step

# Task name, e.g. "KukaReach-v0" or "KukaPushNext-v0".
string task

# Observation before the step (task-specific layout, unitless: see the task's
# documentation for the scale of each entry).
float32[] observation

# The action actually applied, after validation and clipping: normalised
# end-effector displacement (dx, dy, dz) in [-1, 1], multiplied by the
# simulator's max_step (metres) to get the commanded displacement.
float32[] action

# Observation after the step.
float32[] next_observation

# Environment reward: the sparse task-success signal (1 on success, else 0).
# For evaluation only; imitation learners must not train on it.
float32 reward

# The episode ended in a true terminal state (task success).
bool terminated

# The episode was cut by the time limit (not a terminal state).
bool truncated
