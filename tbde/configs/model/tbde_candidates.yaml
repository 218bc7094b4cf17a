# The frontier-candidate policy (tbde.modules.candidates): each robot's 32 nearest frontier targets
# as tokens attend to its pooled map (8 x 8 patches) and to each other; a pointer head scores them.
# One copy of the weights for every robot: it runs on any map size and any team size.
defaults:
  - tbde
  - _self_
name: tbde_candidates
action_head: candidates
candidates: 32
share_params: true
memory: none
d_model: 64
n_layers: 2
n_heads: 4
grid: 8
mlp_hidden: [128]
