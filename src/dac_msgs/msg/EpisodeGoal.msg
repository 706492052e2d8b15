# What the current episode asks, published by the simulator at every reset on
# a latched topic (reliable, transient local, depth 1), so that a subscriber
# that joins later still learns the goal of the episode in progress.

# stamp: simulation time of the reset.
std_msgs/Header header

# Episode id, as in dac_msgs/Transition (an episode replaced before its first
# step keeps its id: the latest goal for an id is the one that counts).
uint64 episode_id

# Task name, e.g. "KukaReach-v0".
string task

# Index of the block to reach (Kuka-Reach) or to push (Kuka-PushNext), and its
# colour name ("red", "green", "blue").
int32 target
string target_colour

# Kuka-PushNext: the block the pushed one must end up next to, and its colour;
# -1 and "" for Kuka-Reach.
int32 next_to
string next_to_colour

# Seed of the episode's layout: env.reset(seed=seed) in-process reproduces it.
int64 seed

# The goal in words, e.g. "reach the red block",
# "push the green block next to the blue one".
string description
