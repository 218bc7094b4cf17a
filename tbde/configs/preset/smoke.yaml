# @package _global_
# A smoke run in seconds (the tests use it): 40 x 40 maps, a 1.5 m LiDAR, a 1-layer 16-wide model.
# Its sizes for one model or objective only: preset_model/smoke_<model>.yaml, preset_algo/smoke_<algo>.yaml.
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
trainer:
  episodes: 4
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
