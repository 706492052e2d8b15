# Progress of a learner, published periodically.

# stamp: wall-clock or simulation time of the report.
std_msgs/Header header

# Environment steps collected into the replay buffer so far.
uint64 env_steps

# Gradient updates performed so far (discriminator and agent steps together
# count as one update).
uint64 gradient_updates

# Success rate in [0, 1] of the latest evaluation; NaN before the first one.
float32 eval_success_rate

# Environment steps at which the latest evaluation ran (0 before the first).
uint64 eval_env_steps

# Named scalar statistics of the latest update (losses, rewards, Q values).
NamedScalar[] statistics
