# TBDE-Net (paper 4.2, Figures 3 and 4): the paper's sizes.
name: tbde
encoder: transformer     # transformer (TBDE-Net's MFE) | cnn (DME-DRL-style)
memory: lstm             # lstm | none (feed-forward head)
share_params: false      # false: one policy and one critic per robot (MADDPG); true: one for the team
d_model: 512
n_layers: 4
n_heads: 8
grid: 3                  # 3x3 patches (74x74 at 222x222)
pool: mean               # mean: average the grid x grid tokens | flatten: concatenate them (keeps where)
distances: false         # true (not in the paper): the planner's path length to each target as one more
                         # input layer of actor and critic, and in the critic's action features
mlp_hidden: [512, 512]
lstm_hidden: 512
head:
  seed_shape: [5, 64, 64]
  deconv_channels: [32, 16]
  skip: false            # true (not in the paper): the last conv also sees the input layers at each cell
  skip_distance_scale: 1.0  # the path-length layer reaches the skip as this x cells (model.distances)
critic:
  mlp_hidden: [512, 512]
  head_hidden: [256]
  action_features: true  # also each robot's chosen cell and its offset, next to the map features
  linear_travel: false   # true (not in the paper; needs distances): Q + a learned linear term in each
                         # robot's travelled path, beside the MLP
cnn:
  channels: [32, 64, 64, 64]
  pooled: 4
