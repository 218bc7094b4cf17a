# tbde-sim: the learned planner in a physics simulator (paper section 6.2, Table 3, Figure 10).
# Schema: tbde.evaluation.sim_run_config.SimRunConfig (the physics: sim.physics.robot / lidar / mapping, sim.control).
#   tbde-sim                                   offices, teams 2,3,4, NF vs TBDE-Net vs NBV, 10 maps (~5 min)
#   tbde-sim maps=/path/to/floorplans          every image / ROS yaml in a folder
#   tbde-sim maps=random n_maps=20 runs=2      the paper's random maps
#   tbde-sim sim.physics.robot.max_speed_mps=0.5 sim.comm_range_m=8 sim.odometry_noise=0.02
#   tbde-sim checkpoint=runs/train/<run>/checkpoints/best.pt video=episode.mp4   (.mp4: pip install "tbde[video]")
#   tbde-sim launcher=ray ray.address=auto       episodes as Ray tasks on a running Ray cluster (docs/cluster.md)
defaults:
  - sim_schema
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
