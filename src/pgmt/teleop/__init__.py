"""Teleoperation in simulation: a policy tracks retargeted G1 frames streamed over a socket.

``python -m pgmt.teleop CHECKPOINT --listen 127.0.0.1:PORT`` waits for a sender (one TCP
connection; ``python -m pgmt.teleop.send CLIP --to 127.0.0.1:PORT`` replays a clip file),
and drives the checkpoint's policy in the matched evaluation's env with the stream as its
reference (`pgmt.envs.reference.StreamSource`). The parts, one job each:

- `wire`: one frame = one text line, the LAFAN1-G1 CSV row behind a timestamp;
- `receiver`: the socket, decoding lines into timestamped rows (malformed ones counted);
- `buffer`: timestamped rows at any rate to rows at the control rate (interpolated);
- `session`: the paced control loop over the env and policy (`pgmt.stream`: rows to
  processed frames, the env, the tracking loop), and its report.
"""
