# @package model
# preset=smoke's sizes of TBDE-Net's LSTM, pixel head, critic and CNN encoder (model=tbde).
lstm_hidden: 16
head:
  seed_shape: [2, 8, 8]
  deconv_channels: [4]
critic:
  mlp_hidden: [16]
  head_hidden: [8]
cnn:
  channels: [4, 8]
  pooled: 2
