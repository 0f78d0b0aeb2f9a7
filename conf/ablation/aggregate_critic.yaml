# @package _global_
# Critic ablation: one aggregate-return head instead of one head per reward group, in both
# stages (its stage 1 is trained separately: the critic type is part of the stage-1 key).
row: aggregate_critic
stage: inject
evaluate: true
model:
  critic_type: aggregate
