# @package _global_
# The small preset: trains on a 2-core CPU in <= 15 minutes (tbde-train experiment=small).
# 6.4 m x 6.4 m maps (64 x 64 at 0.1 m, section 5.1's generator), a 3 m LiDAR, 2 robots, 5 m comm;
# a 2-layer 64-wide Transformer MFE over 8 x 8 patches (tokens concatenated, so where things are
# survives), a 64-unit LSTM; MADDPG with Table 1's batch and buffer.
# Changed from the paper's setting, each because 15 CPU minutes give only 500-1300 Adam updates
# (measured on 30 fresh maps, README "What training achieves here"):
# - model.distances + model.head.skip: the planner's path lengths as an input layer, a skip into
#   the head's last conv, and the travelled path in the critic's action features (without them:
#   random frontier's level);
# - model.critic.linear_travel: Q + a learned linear term in each robot's travel, so the actor's
#   gradient favours shorter targets in every state (without it: 0.77-0.92 of random frontier's
#   time; with it: 0.74-0.83);
# - algo.discount=time: gamma per simulated second, so a long step costs what it lasts;
# - 8 updates per 64-step batch; lr 3e-4 and tau 0.005 (at 1e-3 the greedy policy oscillated);
# - 30 evaluation maps (10 picked "best" checkpoints by noise).
map_size: 64
env:
  sensor_range_m: 3.0
model:
  d_model: 64
  n_layers: 2
  n_heads: 4
  grid: 8
  pool: flatten
  distances: true
  mlp_hidden: [128]
  lstm_hidden: 64
  head:
    seed_shape: [4, 16, 16]
    deconv_channels: [8]
    skip: true
  critic:
    mlp_hidden: [128]
    head_hidden: [64]
    linear_travel: true
algo:
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  tau: 0.005
  discount: time
  updates_per_batch: 8
episodes: 2000
max_minutes: 14
eval:
  every_episodes: 50
  n_maps: 30
checkpoint:
  every_episodes: 200
  replay_buffer: true
