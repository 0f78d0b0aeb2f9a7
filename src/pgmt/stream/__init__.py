"""A checkpoint's policy driven by a reference made on the fly, one frame per control step:
`frames` turns rows (root pose, joint angles) into processed reference frames as a clip file
is processed, `run` builds the env around a `pgmt.envs.reference.StreamSource` and runs the
policy. Teleoperation (`pgmt.teleop`) and joystick locomotion (`pgmt.joystick`) feed it."""
