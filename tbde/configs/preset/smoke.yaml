# @package _global_
# A smoke run in seconds (the tests use it): 40 x 40 maps, a 1.5 m LiDAR, a 1-layer 16-wide model.
map_size: 40
env:
  sensor_range_m: 1.5
train_maps:
  count: 2
model:
  d_model: 16
  n_layers: 1
  n_heads: 2
  mlp_hidden: [16]
  lstm_hidden: 16
  head:
    seed_shape: [2, 8, 8]
    deconv_channels: [4]
  critic:
    mlp_hidden: [16]
    head_hidden: [8]
  cnn:
    channels: [4, 8]
    pooled: 2
trainer:
  episodes: 4
  batch_size: 8
  slice_len: 4
  buffer_size: 256
  warmup_transitions: 16
  updates_per_batch: 1
collector:
  frames_per_batch: 16
eval:
  every_episodes: 2
  n_maps: 2
checkpoint:
  every_episodes: 2
  keep: 2
progress: false
logger:
  backend: csv
  mode: disabled
