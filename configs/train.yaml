# tbde-train: TBDE-Net trained with MADDPG (paper 4.3, Table 1).
#   tbde-train experiment=small                 the small preset: 2-core CPU, <= 15 min, beats random frontier
#   tbde-train                                  the paper's setting (222x222 maps, 4x512 Transformer; GPU advised)
#   tbde-train env.n_robots=3 env.comm_range_m=8 model=cnn model.memory=none collector.workers=2
#   tbde-train resume=runs/train/<run>/checkpoints/last.pt     continue a run (weights, optimisers, counters, RNG)
defaults:
  - env: default
  - model: tbde
  - algo: maddpg
  - collector: default
  - logger: wandb
  - _self_
  - experiment: null

seed: 0
device: auto             # auto (cuda if available) | cpu | cuda | cuda:1
map_size: 222
train_maps:
  count: 10              # the paper's 10 fixed training maps (section 5.1), random starts every episode
  seed: 0                # maps random_map(seed .. seed + count - 1)
episodes: 20000          # the paper converges within 20,000 episodes
max_minutes: null        # wall-clock budget: stop (with a final checkpoint) when it is spent
eval:
  every_episodes: 200    # greedy policy vs nearest frontier on held-out maps
  n_maps: 10
  map_seed: 1000000      # held-out maps: seeds apart from training and from tbde-eval's defaults
  start_seed: 0
checkpoint:
  every_episodes: 1000
  keep: 3                # periodic checkpoints kept (last.pt and best.pt are always kept)
  replay_buffer: false   # also store the replay buffer (exact resume; ~1.2 GB at the paper's size)
resume: null             # a checkpoint to continue from
out: null                # null: Hydra's run folder
progress: true

hydra:
  run:
    dir: runs/train/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
