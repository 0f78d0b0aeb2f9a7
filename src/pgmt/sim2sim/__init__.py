"""Sim-to-sim: an exported policy (`pgmt.export`) run the way a deployment runs it, with numpy,
MuJoCo and onnxruntime only (nothing here imports torch).

- `pgmt.sim2sim.policy`: the ONNX file and its metadata (`DeploymentSpec`).
- `pgmt.sim2sim.world`: one robot in MuJoCo, pgmt's G1 MJCF or another; targets in, IMU and
  joint encoders out.
- `pgmt.sim2sim.reference`: a processed clip read at control steps.
- `pgmt.sim2sim.loop`: observations, actions, terminations and evaluation's metrics.
- `pgmt.sim2sim.video`: the episode drawn with `pgmt.render`.

``python -m pgmt.sim2sim --help`` for the command.
"""
