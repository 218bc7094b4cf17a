# DME-DRL (He et al., ICPADS 2020), the paper's learned baseline: a CNN over the robot's map layers
# with an LSTM, and a direction head: one logit per sector (8 here, as its code), each standing for
# the sector's nearest frontier target (tbde.world.sectors); a masked categorical over the sectors
# that hold one. The centralised critic is TBDE-Net's on the CNN encoder. Shared weights: the CNN
# pools adaptively, so one actor runs any map size and team size (the critic is for the training team).
defaults:
  - tbde
  - _self_
name: dme_drl
action_head: directions
sectors: 8
encoder: cnn
memory: lstm
share_params: true
d_model: 128
mlp_hidden: [128]
lstm_hidden: 64
cnn:
  channels: [16, 32, 32]
  pooled: 4
  downsample: 3  # 222 x 222 -> 74 x 74 before the convs: ~9x cheaper updates on a CPU
critic:
  mlp_hidden: [128]
  head_hidden: [64]
