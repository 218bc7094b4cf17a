# @package model
# preset=smoke's sizes of DME-DRL's LSTM, critic and CNN encoder (model=dme_drl).
lstm_hidden: 16
critic:
  mlp_hidden: [16]
  head_hidden: [8]
cnn:
  channels: [4, 8]
  pooled: 2
