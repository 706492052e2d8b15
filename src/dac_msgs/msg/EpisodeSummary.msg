# Published once when an episode ends (terminated, truncated or reset).

# stamp: simulation time at the end of the episode.
std_msgs/Header header

# Episode id, as in dac_msgs/Transition.
uint64 episode_id

# Task name, e.g. "KukaReach-v0".
string task

# Index of the target block (Kuka-Reach) or of the block to push
# (Kuka-PushNext); -1 when the task has no target.
int32 target

# Number of control steps taken.
uint32 length

# Whether the task was accomplished (the sparse success signal).
bool success

# Sum of environment rewards over the episode.
float64 episode_return

# True if this episode was run without exploration noise to evaluate a policy.
bool evaluation
