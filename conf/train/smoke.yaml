# @package _global_
# One tiny iteration of any row on the CPU: proves the wiring, not the learning.
device: cpu
backend: mujoco
num_envs: 4
iteration_cap: 1
cpu_budget_minutes: null
video_s: 0  # the end-of-run video has its own test
cache_dir: ${hydra:runtime.output_dir}/cache
results_dir: ${hydra:runtime.output_dir}/results
trainer:
  steps_per_env: 4
  loggers: [jsonl]
  progress_bar: false
ppo:
  num_epochs: 1
  num_minibatches: 1
eval:
  episodes_per_cell: 1
  families: [flat, stairs]
  levels: [0, 9]
  horizon_s: 0.2
  batch_size: 4
  min_nonflat_share: 0.0  # a 0.2-s episode barely leaves its start
