"""Roll policies over scenarios and seeds: the shared engine of ``evaluate`` and ``benchmark``.

A *method* is a baseline compensator (``none``, ``fixed``, ``adaptive``: the env's residual
layer with a zero residual on that compensator, which is exactly the baseline) or a saved
SB3 policy (its sidecar JSON says which action layer it was trained on). One rollout runs
``num_seeds`` formations side by side in one VecEnv seeded ``seed0`` (formation k: seed0 + k),
the same seeds for every method, so comparisons are paired. Each formation's first episode
counts; later auto-reset episodes are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.train import ALGO_DEFAULTS, algo_class, check_choice
from formation_env.cli import UsageError, read_json_object
from formation_env.core import ACTION_LAYERS
from formation_env.errors import FormationEnvError
from formation_env.sb3 import make_vec_env

__all__ = ["BASELINES", "TEST_SEED0", "Method", "load_method", "rollout"]

BASELINES = ("none", "fixed", "adaptive")
TEST_SEED0 = 1_000_000  # test seeds: training uses 0.., validation 500,000..
METRICS = ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S", "RMSE_P", "RMSE_S", "effort")


@dataclass
class Method:
    """A policy and the env configuration it acts in."""

    name: str
    env_kwargs: dict[str, Any]
    model: Any = None  # SB3 model, or None for a zero residual (a baseline)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.model is None:
            return np.zeros((obs.shape[0], 2), np.float32)
        action, _ = self.model.predict(obs, deterministic=True)
        return action


def load_method(spec: str, name: str | None = None) -> Method:
    """A baseline name or the path of an SB3 zip with its ``.json`` sidecar. UsageError if
    the file or its sidecar is missing, malformed or names an unknown algorithm or layer,
    if SB3 cannot load the zip, or if the model's spaces do not fit its sidecar's env."""
    if spec in BASELINES:
        return Method(spec, {"action_layer": "residual", "residual_base": spec})
    path = Path(spec)
    if not path.is_file():
        raise UsageError(f"no policy {spec!r}: give one of {', '.join(BASELINES)} or an SB3 .zip path")
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        raise UsageError(f"{path} has no sidecar {sidecar.name} (written by formation-env train)")
    cfg = read_json_object(sidecar, "sidecar").get("config")
    if not isinstance(cfg, dict):
        raise UsageError(f"sidecar {sidecar}: no \"config\" object (written by formation-env train?)")
    try:
        algo = check_choice("algo", cfg.get("algo"), ALGO_DEFAULTS)
        kwargs: dict[str, Any] = {"action_layer": check_choice("layer", cfg.get("layer"), ACTION_LAYERS)}
        if kwargs["action_layer"] == "residual":
            kwargs.update(residual_base=cfg.get("residual_base"), residual_scale=cfg.get("residual_scale"))
        env = make_vec_env(1, **kwargs)  # checks the settings; the spaces the model must have
    except (FormationEnvError, TypeError, ValueError) as exc:
        raise UsageError(f"sidecar {sidecar}: {exc}") from exc
    try:
        model = algo_class(algo).load(path, device="cpu")
    except Exception as exc:  # whatever a truncated, corrupt or foreign zip makes SB3 raise
        raise UsageError(f"cannot load policy {path} as {algo}: {type(exc).__name__}: {exc}") from exc
    for what in ("observation_space", "action_space"):
        want, got = getattr(env, what).shape, getattr(model, what).shape
        if want != got:
            raise UsageError(f"policy {path}: its {what} has shape {got}, but the {kwargs['action_layer']} "
                             f"layer of its sidecar gives {want}")
    return Method(name or path.stem, kwargs, model)


def rollout(method: Method, scenario: str, num_seeds: int = 20, seed0: int = TEST_SEED0,
            record: bool = False) -> dict[str, Any]:
    """Per-seed metrics (arrays (num_seeds,)) of one method on one scenario.

    Returns METRICS arrays, ``failure`` (bool array: collision or divergence), and with
    ``record`` the first episode of formation 0 as ``run``: a
    :class:`baselines.reproduce.Run` (t, q, q_des, q_err, robot positions, v, v_ref; the
    measured signals), which :mod:`baselines.figures` draws as the paper's Fig. 3.
    """
    venv = make_vec_env(num_seeds, scenario=scenario, **method.env_kwargs)
    venv.seed(seed0)
    obs = venv.reset()
    n = num_seeds
    done_once = np.zeros(n, bool)
    out: dict[str, np.ndarray] = {m: np.zeros(n) for m in METRICS}
    failure = np.zeros(n, bool)
    trace: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "q", "q_des", "q_err", "pose", "velocity",
                                                          "v_ref")}
    while not done_once.all():
        if record and not done_once[0]:
            s = venv.core.signals
            for key, values in trace.items():
                values.append(np.array(s[key][0]))
        obs, _, dones, infos = venv.step(method.act(obs))
        if record and not done_once[0]:
            trace["v_ref"][-1] = np.array(venv.core.signals["v_ref"][0])  # what this step applied
        for k in np.flatnonzero(dones[::3] & ~done_once):
            info = infos[3 * k]
            for m in METRICS:
                out[m][k] = info["episode_metrics"][m]
            failure[k] = not info["TimeLimit.truncated"]
            done_once[k] = True
    result: dict[str, Any] = {**out, "failure": failure}
    if record:
        from baselines.reproduce import Run

        series = {k: np.array(v) for k, v in trace.items()}
        result["run"] = Run(method.name, series["t"], series["q"], series["q_des"], series["q_err"],
                            series["pose"][:, :, :2].reshape(-1, 6), series["velocity"], series["v_ref"],
                            None, {m: float(out[m][0]) for m in METRICS})
    return result
