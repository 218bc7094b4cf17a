# TBDE-Net's heads on a CNN map encoder (the DME-DRL-style baseline encoder); everything else as tbde.
defaults:
  - tbde
  - _self_
name: cnn
encoder: cnn
