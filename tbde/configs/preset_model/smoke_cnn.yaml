# @package model
# preset=smoke with model=cnn: as with model=tbde.
defaults:
  - smoke_tbde
