# @package _global_
# PGMT-Fixed: four predefined glimpse locations (see pgmt.models.config) instead of predicted ones.
row: fixed
stage: inject
evaluate: true
model:
  terrain:
    encoder: fixed
