"""The G1 model is accepted by mujoco-warp (CPU device) and its sensors agree with C MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pgmt import robot

mjw = pytest.importorskip("mujoco_warp")
wp = pytest.importorskip("warp")


@pytest.mark.slow
def test_put_model_and_sensor_parity_on_cpu():
    spec = robot.load_g1_spec()
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], contype=1, conaffinity=2
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    data.qpos[2] -= 0.004  # soles a few mm into the floor: every sole capsule in contact
    data.qvel[:6] = (0.1, -0.05, 0.0, 0.2, -0.1, 0.3)  # something for gyro / velocimeter
    mujoco.mj_forward(model, data)
    assert data.ncon == 16  # 4 capsules x 2 end points x 2 feet

    with wp.ScopedDevice("cpu"):
        model_w = mjw.put_model(model)
        data_w = mjw.put_data(model, data, nworld=2, nconmax=64, njmax=256)
        mjw.forward(model_w, data_w)
        sensordata_w = data_w.sensordata.numpy()  # [2, nsensordata]

    assert sensordata_w.shape == (2, model.nsensordata)
    np.testing.assert_allclose(sensordata_w[0], sensordata_w[1])
    for name in robot.SENSOR_NAMES:
        s = model.sensor(name)
        got = sensordata_w[0, s.adr[0] : s.adr[0] + s.dim[0]]
        ref = data.sensor(name).data
        # float32 kernels and an iterative solver: compare at a stated tolerance
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(got, ref, atol=2e-3 * scale, err_msg=name)
