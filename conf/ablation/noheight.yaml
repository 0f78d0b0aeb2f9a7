# @package _global_
# PGMT-NoHeight: perception injection with the terrain input forced to zero (same encoder,
# same shapes, same training otherwise).
row: noheight
stage: inject
evaluate: true
model:
  terrain:
    encoder: none
