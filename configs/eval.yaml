# tbde-eval: compare exploration methods on the same maps and starts (paper section 6.1).
#   tbde-eval                                  the small default (a few minutes)
#   tbde-eval protocol=paper workers=2         the paper's protocol: 100 maps x 10 runs x teams 2,3,4 x 5,8 m
#   tbde-eval maps=/path/to/floorplans         every image / ROS yaml in a folder instead of random maps
#   tbde-eval out=runs/eval-small              run into (or resume) a fixed folder
#   tbde-eval methods=[tbde_net,nearest_frontier,random_frontier] checkpoint=runs/train/<run>/checkpoints/best.pt \
#             team_sizes=[2] map_size=64 env.sensor_range_m=3      a trained policy beside the baselines
#             baselines=[random_frontier,nearest_frontier]         (ratios against both)
defaults:
  - env: default
  - protocol: small
  - _self_

methods: ${protocol.methods}
team_sizes: ${protocol.team_sizes}
comm_ranges_m: ${protocol.comm_ranges_m}
maps: random          # random, or a folder of map files
n_maps: ${protocol.n_maps}
runs: ${protocol.runs}
map_seed: 1000000     # evaluation maps: seeds kept apart from training (0..999999)
map_size: 222
start_seed: 0         # base of the paired start seeds
method_params: {}     # per method: {next_best_view: {lambda_: 0.5}}
baselines: [nearest_frontier]  # table.md / ratios.csv report paired ratios against these swept methods
checkpoint: null      # a tbde-train checkpoint for methods=[tbde_net] (its team size and map size must match)
workers: 2            # processes
out: null             # null: Hydra's run folder; an existing folder resumes its sweep
progress: true

hydra:
  run:
    dir: runs/eval/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
