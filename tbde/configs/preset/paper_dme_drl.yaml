# @package _global_
# DME-DRL on the paper's world (222 x 222 maps, 12 m LiDAR, 5 m communication): trained by MADDPG
# alone, as in its paper (no behaviour cloning), with the time reward (env.reward.kind: time) and
# potential-based shaping by explored fraction under the learner's own discount (0.95 per second;
# Ng et al. 1999) on the paper's 10 training maps, 3 robots (the shared actor then runs teams of 2 to 4);
# tbde-train preset=paper_dme_drl (<= 55 min on 2 CPU cores).
defaults:
  - override /model: dme_drl
env:
  n_robots: 3
  reward:
    kind: time
    shaping: 100.0
    shaping_gamma: 0.95
algo:
  gamma: 0.95
  tau: 0.005
  discount: time
  batch_size: 32
  slice_len: 8
  buffer_size: 5000
  warmup_transitions: 256
  updates_per_batch: 4
trainer:
  episodes: 5000
  max_minutes: 55
collector:
  frames_per_batch: 64
eval:
  every_episodes: 50
  n_maps: 10
checkpoint:
  every_episodes: 100
logger:
  backend: csv
  mode: disabled
