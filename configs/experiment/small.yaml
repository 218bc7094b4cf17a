# @package _global_
# The small preset: trains on a 2-core CPU in <= 15 minutes (tbde-train experiment=small).
# 9.6 m x 9.6 m maps (96 x 96 at 0.1 m, section 5.1's generator), a 4 m LiDAR, 2 robots, 5 m comm;
# a 2-layer 64-wide Transformer MFE and a 64-unit LSTM; everything else as the paper's setting.
map_size: 96
env:
  sensor_range_m: 4.0
model:
  d_model: 64
  n_layers: 2
  n_heads: 4
  mlp_hidden: [128]
  lstm_hidden: 64
  head:
    seed_shape: [4, 24, 24]
    deconv_channels: [8]
  critic:
    mlp_hidden: [128]
    head_hidden: [64]
episodes: 600
max_minutes: 14
eval:
  every_episodes: 50
  n_maps: 10
checkpoint:
  every_episodes: 200
  replay_buffer: true
