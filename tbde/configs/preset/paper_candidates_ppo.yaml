# @package _global_
# The shipped tbde_net's RL stage: PPO (algo=ppo: ClipPPOLoss, GAE, the centralised value critic)
# from the behaviour-cloned candidate policy (preset=paper_candidates, shipped as
# tbde/checkpoints/tbde_candidates_bc.pt), with the time reward on 200 training maps, 3 robots
# and 5 m communication; the shared actor then runs teams of 2 to 4. best.pt is chosen on the
# 10 held-out maps every 40 episodes. tbde-train preset=paper_candidates_ppo (<= 80 min, 2 CPU cores).
defaults:
  - override /model: tbde_candidates
  - override /algo: ppo
init: tbde/checkpoints/tbde_candidates_bc.pt
env:
  n_robots: 3
  comm_range_m: 5.0
  reward:
    kind: time
train_maps:
  count: 200
trainer:
  episodes: 3000
  max_minutes: 80
  actor_warmup_updates: 64
collector:
  frames_per_batch: 256
eval:
  every_episodes: 40
  n_maps: 10
checkpoint:
  every_episodes: 40
  keep: 20
logger:
  backend: csv
  mode: disabled
