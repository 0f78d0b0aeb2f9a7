task: train
row: ours
stage: inject
seed: 0
device: cuda
backend: auto
num_envs: 15360
matmul_precision: high
cuda_alloc_conf: expandable_segments:True
iterations:
  pretrain: 10000
  inject: 10000
iteration_cap: null
cpu_budget_minutes: 4.0
video_s: 3.0
evaluate: true
checkpoint: null
pretrain_checkpoint: benchmarks/runs/lafan1_stage1/checkpoints/iter_0006842.pt
cache_dir: .gpudata/cache
results_dir: ablations/results
motion:
  dataset: ${oc.env:PGMT_LAFAN1_DIR,null}
  fps: 50.0
  cache_dir: null
  max_frames: null
  tag: null
  tag_rules:
    walk*: locomotion
    run*: locomotion
    sprint*: locomotion
    jumps*: dynamic
    fight*: dynamic
    dance*: expressive
    fallAndGetUp*: ground
  contacts:
    height_threshold_m: 0.03
    speed_threshold_mps: 0.35
    ground_percentile: 1.0
    min_run_frames: 2
  validation:
    quat_norm_warn: 0.001
    quat_norm_error: 0.1
    joint_limit_tol_rad: 0.0001
    body_check_warn_m: 0.01
    body_check_error_m: 0.1
    min_root_height_m: -0.5
    max_root_distance_m: 10000.0
    max_root_speed_mps: 15.0
    quat_order_margin: 0.1
    quat_order_min_up: 0.5
    max_upside_down_fraction: 0.5
    max_feet_above_pelvis_fraction: 0.5
    degrees_threshold_rad: 6.2832
    degrees_min_joints: 3
    joint_limit_error_rad: 3.1416
    max_duration_s: 3600.0
sampler:
  bin_length_s: 1.0
  uniform_floor: 0.2
  ema_alpha: 0.001
  kernel_bins: 3
  kernel_decay: 0.5
terrain:
  tile_size_m: 8.0
  resolution_m: 0.05
  num_levels: 10
  num_cols: 10
  proportions:
    flat: 0.1
    slopes: 0.2
    stairs: 0.3
    boxes: 0.2
    rough: 0.2
  border_m: 2.0
  tile_margin_m: 0.25
  platform_half_m: 0.25
  collision:
    flat: box
    slopes: hfield
    stairs: box
    boxes: box
    rough: hfield
  solid_depth_m: 0.5
  friction:
  - 1.0
  - 0.005
  - 0.0001
elevation:
  size: 21
  resolution_m: 0.1
  noise_std_m: 0.01
  offset_max_m: 0.02
  dropout_prob: 0.02
  missing_value: 0.0
  delay_min_frames: 0
  delay_max_frames: 2
curriculum:
  proportions: null
  init_max_level: 0
  promote_on_complete: 1
  demote_on_failure: 1
  reroll_at_max: true
  compat:
    ground:
      flat: 9
      rough: 3
    dynamic:
      flat: 9
      slopes: 6
      stairs: 5
      boxes: 5
      rough: 9
sim:
  backend: mujoco
  num_worlds: 64
  device: cpu
  decimation: 4
  nthread: 0
  nconmax: 48
  njmax: 192
  nccdmax: 16
  use_cuda_graph: true
env:
  stage: pretrain
  num_envs: 64
  backend: mujoco
  device: cpu
  decimation: 4
  num_future: 5
  history_len: 10
  action_clip: 25.0
  seed: 0
  adaptive_sampling: true
  cuda_graphs: true
  compile: false
  rewards:
    terms:
      upper_link_pos:
        weight: 1.0
        group: upper
        params:
          std: 0.3
      upper_link_ori:
        weight: 1.0
        group: upper
        params:
          std: 0.4
      upper_link_lin_vel:
        weight: 0.5
        group: upper
        params:
          std: 1.0
      upper_link_ang_vel:
        weight: 0.5
        group: upper
        params:
          std: 3.14
      upper_joint_pos:
        weight: 1.0
        group: upper
        params:
          std: 0.5
      upper_joint_vel:
        weight: 0.5
        group: upper
        params:
          std: 5.0
      lower_ta_link_pos:
        weight: 0.5
        group: lower
        params:
          std: 0.3
      lower_ta_link_ori:
        weight: 2.0
        group: lower
        params:
          std: 0.4
      lower_link_lin_vel:
        weight: 0.5
        group: lower
        params:
          std: 1.0
      lower_link_ang_vel:
        weight: 0.5
        group: lower
        params:
          std: 3.14
      lower_ta_joint_pos:
        weight: 0.5
        group: lower
        params:
          std: 0.5
      lower_joint_vel:
        weight: 0.5
        group: lower
        params:
          std: 5.0
      root_ori:
        weight: 0.5
        group: aux
        params:
          std: 0.4
      corrected_root_vel:
        weight: 2.0
        group: aux
        params:
          std: 0.5
      floating_anchor_pos:
        weight: 1.0
        group: aux
        params:
          std: 0.3
      recovery_upward_vel:
        weight: 12.5
        group: aux
        params:
          max_speed: 1.0
          height_margin: 0.1
      pelvis_vertical_acc:
        weight: -0.001
        group: aux
        params: {}
      ee_acc_mismatch:
        weight: -0.001
        group: aux
        params: {}
      action_rate:
        weight: -0.05
        group: aux
        params: {}
      joint_limit:
        weight: -15.0
        group: aux
        params: {}
      undesired_contact:
        weight: -0.1
        group: aux
        params:
          threshold: 1.0
      head_torso_impact:
        weight: -1.0e-05
        group: aux
        params:
          threshold: 0.0
      touchdown_quality:
        weight: 10.0
        group: terrain
        params:
          std: 0.05
      ref_contact_match:
        weight: 1.5
        group: terrain
        params: {}
      slip:
        weight: -1.0
        group: terrain
        params: {}
      stumble:
        weight: -20.0
        group: terrain
        params:
          ratio: 2.0
      contact_switching:
        weight: -30.0
        group: terrain
        params:
          min_phase_s: 0.1
      contact_force:
        weight: -1.0e-06
        group: terrain
        params:
          max_force: 400.0
    scale_by_dt: true
    contact_force_threshold: 5.0
    touchdown_probe_half_extent:
    - 0.1
    - 0.04
  relaxation:
    families:
    - slopes
    - stairs
    - boxes
    tau_per_level:
      link_pos: 0.01
      link_ori: 0.03
      joint_pos: 0.03
    tau_max:
      link_pos: 0.08
      link_ori: 0.25
      joint_pos: 0.25
    alpha:
      link_pos: 1.0
      link_ori: 1.0
      joint_pos: 1.0
  position_correction:
    lambda_pos: 1.0
    max_correction: 0.5
    gate_speed: 0.3
  terminations:
    anchor_height: 0.25
    anchor_ori: 0.8
    ee_height: 0.25
    delay_base_steps: 0
    delay_per_level_steps: 1.0
    delay_max_steps: 10
    horizon_s: 10.0
    end_of_clip: truncate
    recovery_grace_s: 4.0
  randomization:
    enabled: true
    friction:
    - 0.3
    - 1.6
    mass_scale:
    - 0.9
    - 1.1
    com_offset: 0.02
    com_bodies:
    - pelvis
    - torso_link
    push_interval_s:
    - 1.0
    - 3.0
    push_vel_xy: 0.5
    push_vel_z: 0.2
    action_delay_steps:
    - 0
    - 2
    obs_noise:
      anchor_ori: 0.05
      ang_vel: 0.2
      joint_pos: 0.01
      joint_vel: 0.5
    encoder_bias: 0.01
    init_joint_pos: 0.05
    init_root_pos_xy: 0.05
    init_root_yaw: 0.1
    init_root_vel: 0.1
  recovery:
    enabled: true
    pool_path: null
    max_fraction: 0.2
    survival_start: 0.5
    survival_full: 0.9
    ema: 0.05
  placement:
    window_samples: 16
    candidates: 16
    jitter_m: 0.5
    flat_tol_m: 0.02
    foot_half_extent_m:
    - 0.06
    - 0.03
    contact_reach_m: 0.03
    nonflat_height_m: 0.01
model:
  _target_: pgmt.models.policy.build_policy
  priv_dim: 0
  obs_dim: 96
  history_len: 10
  ref_dim: 61
  num_ref_frames: 5
  action_dim: 29
  map_size: 21
  map_resolution_m: 0.1
  token_dim: 128
  num_heads: 4
  rope_base: 10000.0
  activation: elu
  actor_hidden_dims:
  - 512
  - 256
  - 128
  init_std: 1.0
  reward_groups:
  - upper
  - lower
  - aux
  stage: pretrain
  terrain_gate:
    mode: scheduled
    open_iterations: 200
    init: 0.0
  terrain:
    _target_: pgmt.models.terrain.GlimpseTerrainEncoder
    num_glimpses: 4
    max_offset_m: 0.8
    crop_size: 5
    crop_spacing_m: 0.1
    selector_hidden_dims:
    - 256
    - 128
    token_hidden_dims:
    - 64
  critic:
    _target_: pgmt.models.heads.CriticHead
    critic_type: split
    hidden_dims:
    - 512
    - 256
    - 128
ppo:
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  clip_value_loss: true
  entropy_coeff: 0.005
  value_loss_coeff: 1.0
  group_advantage_weights: {}
  num_epochs: 5
  num_minibatches: 4
  micro_batches: 1
  lr: 0.001
  warm_start_lr: true
  adaptive_lr: true
  desired_kl: 0.01
  lr_factor: 1.5
  lr_min: 1.0e-05
  lr_max: 0.01
  max_grad_norm: 1.0
  max_nonfinite_steps: 20
trainer:
  steps_per_env: 24
  max_iterations: 30000
  seed: 0
  stage: pretrain
  time_budget_s: 190
  compact_rollout: true
  normalize_observations: true
  normalize_keys: null
  normalizer_std_floor: 0.05
  normalizer_clip: 10.0
  save_every: 25
  plot_every: 100
  loggers:
  - jsonl
  wandb_project: pgmt
  wandb_entity: null
  wandb_tags: []
  wandb_group: null
  progress_bar: false
  compile_model: false
  release_cache: false
eval:
  protocol_seed: 0
  episodes_per_cell: 192
  families:
  - flat
  - slopes
  - stairs
  - boxes
  - rough
  levels:
  - 0
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  horizon_s: 30.0
  batch_size: 4096
  contact_force_threshold_n: 5.0
  result_name: eval_result.json
  min_nonflat_share: 0.1
  videos: 0
  video_s: 10.0
  randomization: true
  held_frames: false
  pushes: []
