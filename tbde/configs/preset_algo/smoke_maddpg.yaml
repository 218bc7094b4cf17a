# @package algo
# preset=smoke's replay and updates for MADDPG (algo=maddpg; PPO runs its own defaults).
batch_size: 8
slice_len: 4
buffer_size: 256
warmup_transitions: 16
updates_per_batch: 1
