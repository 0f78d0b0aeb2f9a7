# Row manifest: every row of the paper's main table and figures -> its config -> its result.
#
# kind: trained  -> trained and evaluated by this project with `config` (a Hydra override of
#                   `python -m pgmt.run`); its numbers come ONLY from `result`
#                   (written by pgmt.eval.results.collect), never from this file.
# kind: quoted   -> cannot be trained here; `values` are quoted from `source` (citation key
#                   `cite`) and shown marked with `mark`. Quoted numbers live only here.
# `result` paths are relative to this file's folder and must be named <row>.json.
# Value keys (pgmt.eval.results.VALUE_KEYS): completion_pct, l9_pct, body_pos_err_m,
# body_ori_err_deg, joint_rmse_rad, contact_f1, s_per_iteration, peak_gpu_mem_gib, envs_per_gpu.
schema_version: 1

groups:
  - name: flat_only
    title: Flat-only baselines on terrains
  - name: terrain
    title: Comparisons trained on terrains
  - name: ours
    title: null

rows:
  - name: pretrain
    display: PGMT-Pretrain
    group: flat_only
    kind: trained
    config: +ablation=pretrain
    result: results/pretrain.json

  - name: rgmt
    display: RGMT-Reimpl
    cite: ma2026robust
    group: flat_only
    kind: trained
    config: +ablation=rgmt
    result: results/rgmt.json

  - name: sonic_external
    display: SONIC v1.1 External
    cite: luo2026sonic
    group: flat_only
    kind: quoted
    mark: "†"
    source: >-
      PGMT paper, Table "Evaluation performance and observed training cost" (tab:main_results):
      the external SONIC v1.1 checkpoint (luo2026sonic) evaluated by the PGMT authors with
      re-audited adapters and checkpoint-native controllers on their 9,600-episode protocol.
    values:
      completion_pct: 25.09
      l9_pct: 20.73
      body_pos_err_m: 0.1204
      body_ori_err_deg: 36.42
      joint_rmse_rad: 0.2650
      contact_f1: 0.8232
      s_per_iteration: null
      peak_gpu_mem_gib: null
      envs_per_gpu: null

  - name: perceptive_bfm
    display: Perceptive BFM (paper-reported)
    cite: wang2026perceptive
    group: terrain
    kind: quoted
    mark: "*"
    source: >-
      PGMT paper, Table "Evaluation performance and observed training cost" (tab:main_results),
      which quotes the completion rate reported by the Perceptive BFM work (wang2026perceptive)
      under that work's own evaluation.
    values:
      completion_pct: 55.1
      l9_pct: null
      body_pos_err_m: null
      body_ori_err_deg: null
      joint_rmse_rad: null
      contact_f1: null
      s_per_iteration: null
      peak_gpu_mem_gib: null
      envs_per_gpu: null

  - name: noheight
    display: PGMT-NoHeight
    group: terrain
    kind: trained
    config: +ablation=noheight
    result: results/noheight.json

  - name: cnn
    display: PGMT-CNN
    group: terrain
    kind: trained
    config: +ablation=cnn
    result: results/cnn.json

  - name: 2glimpse
    display: PGMT-2Glimpse
    group: terrain
    kind: trained
    config: +ablation=2glimpse
    result: results/2glimpse.json

  - name: fixed
    display: PGMT-Fixed
    group: terrain
    kind: trained
    config: +ablation=fixed
    result: results/fixed.json

  - name: ours
    display: PGMT-Ours
    group: ours
    kind: trained
    config: +ablation=ours
    result: results/ours.json

  # Not a row of the main table: the aggregate-return critic of the critic figure.
  - name: aggregate_critic
    display: PGMT-AggregateCritic
    group: terrain
    kind: trained
    in_table: false
    config: +ablation=aggregate_critic
    result: results/aggregate_critic.json

figures:
  ablation:
    reference: ours
    variants: [noheight, cnn, 2glimpse, fixed]
  critic:
    split: ours
    aggregate: aggregate_critic
