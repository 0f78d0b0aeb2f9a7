# @package _global_
# PGMT-2Glimpse: two terrain glimpses instead of four.
row: 2glimpse
stage: inject
evaluate: true
model:
  terrain:
    num_glimpses: 2
