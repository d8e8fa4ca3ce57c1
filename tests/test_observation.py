"""The observation layout (formation_env.envs.observation) against what the step writes:
every index recomputed from the layers' signals, independently of the kernel."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env import geometry
from formation_env.envs import constants, observation
from formation_env.envs.core import FormationCore
from formation_env.envs.parallel import FormationParallelEnv
from formation_env.errors import ConfigError

CLIP = constants.OBS_CLIP


def _expected(core: FormationCore, action: np.ndarray) -> dict[str, np.ndarray]:
    """Each field (N, 3, size) from core.signals and the robot's limits, in float64."""
    s = core.signals
    n = core.n
    lim = core.robot.limits
    v_max = np.array([lim.u_max, lim.w_max])
    acc = np.array([lim.du_max, lim.dw_max])
    pose = s["pose"]
    psi = pose[..., 2]
    c, sn = np.cos(psi), np.sin(psi)
    xd = geometry.inverse(s["q_des"]).reshape(n, 3, 2)
    dx, dy = xd[..., 0] - pose[..., 0], xd[..., 1] - pose[..., 1]
    path = np.pi / 2 - s["q_des"][:, 2:3]  # the path's heading, from +x
    per_robot = np.ones((1, 3, 1))
    out = {
        "q_err": s["q_err"][:, None, :] / np.array([1, 1, np.pi, 1, 1, np.pi]) * per_robot,
        "q_des_dot": s["q_des_dot"][:, None, :] / np.array([0.5, 0.5, 1, 0.5, 0.5, 1]) * per_robot,
        "own_error": np.stack([c * dx + sn * dy, -sn * dx + c * dy], axis=-1),
        "path_heading": np.stack([np.sin(path - psi), np.cos(path - psi)], axis=-1),
        "velocity": s["velocity"] / v_max,
        "robot_id": np.broadcast_to(np.eye(3), (n, 3, 3)),
        "prev_action": np.clip(action, -1.0, 1.0),
    }
    if core.action_layer != "velocity":
        out.update(v_d=s["v_d"] / v_max, v_d_dot=s["v_d_dot"] / acc, v_err=s["v_err"] / v_max)
    if core.action_layer == "residual":
        out["v_ref_base"] = s["v_ref_base"] / core.ref_max
    return out


@pytest.mark.parametrize("layer", ["velocity", "compensation", "residual"])
def test_every_index_holds_its_field(layer):
    core = FormationCore(3, "train", action_layer=layer)
    core.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(25):
        action = rng.uniform(-1.5, 1.5, (3, 3, 2))  # beyond +-1: prev_action is the clipped one
        obs = core.step(action)[0]
    expected = _expected(core, action)
    fields = observation.fields(layer)
    assert [f.name for f in fields] == list(expected)
    assert obs.shape[-1] == observation.obs_dim(layer) == sum(f.size for f in fields)
    for f in fields:
        want = np.clip(expected[f.name], -CLIP, CLIP) if f.clipped else expected[f.name]
        np.testing.assert_allclose(obs[..., f.index], want, rtol=2e-6, atol=2e-6, err_msg=f.name)


def test_fields_tile_the_vector_without_gaps():
    end = 0
    for f in observation.FIELDS:
        assert f.offset == end
        end += f.size
    assert end == observation.obs_dim("residual")
    assert (observation.obs_dim("velocity"), observation.obs_dim("compensation")) == (23, 29)


@pytest.mark.parametrize("face", [FormationParallelEnv])
def test_the_faces_docstrings_show_the_layout_table(face):
    assert observation.table() in face.__doc__.replace("\n    ", "\n")


def test_an_unknown_layer_is_a_config_error():
    with pytest.raises(ConfigError, match="action_layer 'torque'"):
        observation.fields("torque")
