# @package _global_
# The frontier-candidate policy on the paper's world (222 x 222 maps, 12 m LiDAR), one checkpoint for
# teams of 2 to 4: behaviour cloning by DAgger over next-best-view (the best classical method of the
# paper's protocol here), then no RL updates (trainer.episodes: 0); tbde-train preset=paper_candidates.
defaults:
  - override /model: tbde_candidates
trainer:
  episodes: 0
  warm_start:
    episodes: 240
    teacher: next_best_view
    beta_episodes: 80
    updates_per_episode: 8
    batch_size: 32
    capacity: 8000
    team_sizes: [2, 3, 4]
eval:
  n_maps: 10
logger:
  backend: csv
  mode: disabled
