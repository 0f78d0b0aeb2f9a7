# @package _global_
# PGMT-Ours: stage 1, then perception injection with 4 motion-conditioned terrain glimpses.
row: ours
stage: inject
evaluate: true
