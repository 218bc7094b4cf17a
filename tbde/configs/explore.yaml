# tbde-explore: one exploration episode; metrics on stdout, final_map.png, metrics.json, progress.csv in out
# (and an animation of the episode with video=<path>.gif or .mp4).
# Schema: tbde.evaluation.config.ExploreConfig.
#   tbde-explore                                             nearest frontier, 2 robots, a random 222x222 map
#   tbde-explore method=assignment method.utility=cluster env.n_robots=3 env.comm_range_m=8
#   tbde-explore map=floor.yaml out=runs/floor               a ROS map_server map (or a PNG/PGM image)
#   tbde-explore video=runs/explore/episode.gif              also the episode as a GIF (video_fps=10);
#                                                            .mp4 needs pip install "tbde[video]"
#   tbde-explore method=tbde_net checkpoint=runs/train/<run>/checkpoints/best.pt map_size=64 env.sensor_range_m=3
defaults:
  - explore_schema
  - env: default
  - method: nearest_frontier
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none

hydra:
  # Hydra writes nothing: no run folder, no .hydra, no log file (tbde/cli/command.py)
  run:
    dir: .
  sweep:
    dir: .
    subdir: .
  output_subdir: null
  job:
    chdir: false
