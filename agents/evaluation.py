"""Roll policies over scenarios and seeds: the shared engine of ``evaluate``, ``benchmark``
and the validation of ``train``.

A *method* is a baseline compensator (``none``, ``fixed``, ``adaptive``: the env's residual
layer with a zero residual on that compensator, which is exactly the baseline), a policy of
``train --backend rllib`` (exported TorchScript or RLlib checkpoint, with its sidecar) or a
saved SB3 policy: any SB3 zip of an algorithm with Box actions (SB3_ALGOS), told where it acts
(algorithm, action layer, residual settings) by its sidecar JSON (docs/sidecar.md) or, for a
zip without one, by :class:`PolicySpec` (the ``--algo``/``--layer``/... flags; the
algorithm can also be read from SB3's saved data). One rollout runs ``num_seeds``
formations side by side in one VecEnv seeded ``seed0`` (formation k: seed0 + k), the same
seeds for every method, so comparisons are paired. Each formation's first episode counts;
later auto-reset episodes are ignored.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.models import RECURRENT_ALGOS, SB3_ALGOS, SIDECAR_FORMAT, algo_class, check_choice
from agents.stats import mean_ci95
from formation_env.cli import UsageError, read_json_object
from formation_env.compensation import COMPENSATORS
from formation_env.envs.action_layers import ACTION_LAYERS
from formation_env.envs.sb3 import make_vec_env
from formation_env.errors import FormationEnvError

__all__ = ["BASELINES", "PAIRED_METRICS", "TEST_SEED0", "Method", "PolicySpec", "flag", "is_exported",
           "load_method", "paired_differences", "read_sidecar", "rollout", "zip_algorithms"]

#: the baselines: the paper's compensators by name (the registry's names)
BASELINES = COMPENSATORS.names
TEST_SEED0 = 1_000_000  # test seeds: training uses 0.., validation 500,000..
METRICS = ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S", "RMSE_P", "RMSE_S", "effort")
PAIRED_METRICS = ("IAE_P", "IAE_S")
_RESIDUAL_ONLY = ("residual_base", "residual_scale")


@dataclass(frozen=True)
class PolicySpec:
    """What running a policy zip needs to know; None: not said (a sidecar's or the
    default's value then)."""

    algo: str | None = None
    layer: str | None = None
    residual_base: str | None = None
    residual_scale: tuple[float, float] | None = None
    obs_history: int | None = None
    num_robots: int | None = None

    def given(self) -> dict[str, Any]:
        """The fields that are set."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


def flag(key: str) -> str:
    """The command-line flag of a PolicySpec field."""
    return "--" + key.replace("_", "-")


@dataclass
class Method:
    """A policy and the env configuration it acts in."""

    name: str
    env_kwargs: dict[str, Any]
    model: Any = None  # SB3 model, or None for a zero residual (a baseline)
    source: dict[str, Any] = field(default_factory=dict)  # what it is and where from (the JSON's "methods")
    #: whether the model's predict carries a state (RecurrentPPO's LSTM): act then passes
    #: the state of the last call and the episode starts, as SB3's own evaluation does
    recurrent: bool = False
    _state: Any = field(default=None, repr=False)

    def reset_state(self) -> None:
        """Forget the recurrent state (before a new rollout)."""
        self._state = None

    def act(self, obs: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """Deterministic actions, one row per VecEnv slot. ``episode_start`` (bool per slot:
        its episode begins with this observation) resets a recurrent model's state there;
        None: every slot starts (a recurrent model's first call)."""
        if self.model is None:
            return np.zeros((obs.shape[0], 2), np.float32)
        if not self.recurrent:
            action, _ = self.model.predict(obs, deterministic=True)
            return action
        if episode_start is None:
            episode_start = np.ones(obs.shape[0], dtype=bool)
        action, self._state = self.model.predict(obs, state=self._state, episode_start=episode_start,
                                                 deterministic=True)
        return action


def read_sidecar(path: Path) -> PolicySpec:
    """The PolicySpec in the sidecar JSON at ``path`` (any format up to SIDECAR_FORMAT; its
    ``config`` object: ``algo`` and ``layer`` required, the residual settings optional).
    UsageError naming the file if it is missing, malformed or names an unknown algorithm or
    layer. The residual settings are checked with the env, by :func:`load_method`."""
    data = read_json_object(path, "sidecar")
    fmt = data.get("format", 1)
    if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
        raise UsageError(f"sidecar {path}: \"format\" must be an integer >= 1, got {fmt!r}")
    if fmt > SIDECAR_FORMAT:
        raise UsageError(f"sidecar {path}: format {fmt} is newer than this formation-env reads "
                         f"(up to {SIDECAR_FORMAT}); upgrade formation-env")
    cfg = data.get("config")
    if not isinstance(cfg, dict):
        raise UsageError(f"sidecar {path}: no \"config\" object (written by formation-env train?)")
    for key, known in (("algo", SB3_ALGOS), ("layer", ACTION_LAYERS)):
        if key not in cfg:
            raise UsageError(f"sidecar {path}: \"config\" has no \"{key}\" (one of {', '.join(known)})")
    try:
        algo = check_choice("algo", cfg["algo"], SB3_ALGOS)
        layer = check_choice("layer", cfg["layer"], ACTION_LAYERS)
    except FormationEnvError as exc:
        raise UsageError(f"sidecar {path}: {exc}") from exc
    scale = cfg.get("residual_scale")
    if isinstance(scale, list):  # JSON has no tuples; a bad one stays as it is for the env to name
        scale = tuple(scale)
    history = cfg.get("obs_history", 0)
    if isinstance(history, bool) or not isinstance(history, int) or history < 0:
        raise UsageError(f"sidecar {path}: \"obs_history\" must be an integer >= 0, got {history!r}")
    robots = cfg.get("num_robots", 3)  # absent: 3 (every sidecar before num_robots existed)
    if isinstance(robots, bool) or not isinstance(robots, int) or robots < 3:
        raise UsageError(f"sidecar {path}: \"num_robots\" must be an integer >= 3, got {robots!r}")
    return PolicySpec(algo, layer, cfg.get("residual_base"), scale, history, robots)


def zip_algorithms(path: Path) -> tuple[str, ...]:
    """The SB3 algorithms that save a zip like ``path``, the likeliest first; () if its
    saved data does not tell. Read from the zip's ``data`` member (the JSON that
    ``stable_baselines3.common.save_util.load_from_zip_file`` decodes; read here as plain
    JSON, nothing unpickled): SB3 stores no algorithm name, but its policy class's module
    and the hyperparameters it keeps do: PPO and A2C share ActorCriticPolicy (only PPO keeps
    clip_range), SAC has its SACPolicy, TD3 and DDPG share TD3Policy (DDPG is TD3 with
    policy_delay 1, target_noise_clip 0 and target_policy_noise 0.1; either class runs
    either's policy). UsageError if ``path`` is not an SB3 zip."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise UsageError(f"not a Stable-Baselines3 model zip ({type(exc).__name__}: {exc})") from exc
    policy = data.get("policy_class") if isinstance(data, dict) else None
    module = policy.get("__module__") if isinstance(policy, dict) else None
    if module == "stable_baselines3.common.policies":
        return ("ppo",) if "clip_range" in data else ("a2c",) if "vf_coef" in data else ()
    if module == "stable_baselines3.sac.policies":
        return ("sac",)
    if module == "sb3_contrib.common.recurrent.policies":
        return ("recurrent_ppo",)
    if module == "stable_baselines3.td3.policies":
        ddpg_settings = {"policy_delay": 1, "target_noise_clip": 0.0, "target_policy_noise": 0.1}
        ddpg = all(data.get(k) == v for k, v in ddpg_settings.items())
        return ("ddpg", "td3") if ddpg else ("td3", "ddpg")
    return ()


def _resolve(path: Path, given: PolicySpec) -> tuple[PolicySpec, str]:
    """The zip's PolicySpec from its sidecar (``given`` may fill what it leaves open, but
    not contradict it) or from ``given`` alone; and where it came from (for messages)."""
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        if given.layer != "residual":
            wrong = [flag(k) for k in _RESIDUAL_ONLY if getattr(given, k) is not None]
            if wrong and given.layer:
                raise UsageError(f"{' and '.join(wrong)}: for --layer residual only, not {given.layer}")
        return given, "the flags"
    own = read_sidecar(sidecar)
    for key, value in given.given().items():
        theirs = getattr(own, key)
        if key in _RESIDUAL_ONLY and own.layer != "residual":
            raise UsageError(f"{flag(key)}: for the residual layer only; sidecar {sidecar} says layer "
                             f"{own.layer}")
        if theirs is not None and theirs != value:
            shown = " ".join(map(str, value)) if isinstance(value, tuple) else value
            raise UsageError(f"{flag(key)} {shown} contradicts sidecar {sidecar} ({key} "
                             f"{json.dumps(theirs)}); drop the flag (the sidecar says how it was trained)")
    filled = {k: v for k, v in given.given().items() if getattr(own, k) is None}
    return dataclasses.replace(own, **filled), f"sidecar {display_path(sidecar)}"


def _check_spaces(model: Any, env: Any, path: Path, layer: str, origin: str) -> None:
    """UsageError unless the model's observations have the env's shape and its actions are
    the env's exact Box (SB3 maps a policy's outputs into the model's own bounds)."""
    from gymnasium import spaces

    for what in ("observation_space", "action_space"):
        want, got = getattr(env, what), getattr(model, what)
        if not isinstance(got, spaces.Box):
            problem = f"its {what} is {got}, not a Box"
        elif got.shape != want.shape:
            problem = f"its {what} has shape {got.shape}"
        elif what == "action_space" and not (np.array_equal(got.low, want.low)
                                             and np.array_equal(got.high, want.high)):
            problem = f"its action_space is {got}"
        else:
            continue
        fits = [other for other in ACTION_LAYERS if other != layer and what == "observation_space"
                and make_vec_env(1, action_layer=other).observation_space.shape == got.shape]
        raise UsageError(f"policy {path}: {problem}, but the {layer} layer ({origin}) gives {want}"
                         + (f"; it fits the {fits[0]} layer" if fits else ""))


def load_method(spec: str, name: str | None = None, given: PolicySpec | None = None) -> Method:
    """A baseline name, the path of an SB3 zip, or a ``train --backend rllib`` policy (its
    exported ``.pt`` or its RLlib checkpoint directory, each with its sidecar). The zip's
    algorithm, layer and residual settings come from its ``.json`` sidecar if it has one
    (``given``, the flags, may only agree with it or fill what it leaves open), else from
    ``given`` (``layer`` required; ``algo`` unless :func:`zip_algorithms` tells it).
    UsageError, before anything runs, if the file is missing, its sidecar malformed, a
    required setting missing, the algorithm at odds with the zip's saved data, the zip not
    loadable, or the model's observation or action space not the env's of its layer."""
    given = given or PolicySpec()
    if spec in BASELINES:  # the robot count is the env's; every other setting is the policy's
        others = [k for k in given.given() if k != "num_robots"]
        if others:
            raise UsageError(f"{', '.join(map(flag, others))}: for a policy zip; {spec} is a baseline")
        kwargs = {"action_layer": "residual", "residual_base": spec}
        if given.num_robots and given.num_robots != 3:
            kwargs["num_robots"] = given.num_robots
        return Method(spec, kwargs, source={"baseline": spec, **({"num_robots": kwargs["num_robots"]}
                                                               if "num_robots" in kwargs else {})})
    path = Path(spec)
    if is_exported(path):
        return _load_exported(path, name, given)
    if not path.is_file():
        raise UsageError(f"no policy {spec!r}: give one of {', '.join(BASELINES)}, an SB3 .zip path, an "
                         "exported .pt policy or an RLlib checkpoint directory")
    resolved, origin = _resolve(path, given)
    as_algo = f" as {resolved.algo}" if resolved.algo else ""
    try:
        known = zip_algorithms(path)
    except UsageError as exc:
        raise UsageError(f"cannot load policy {path}{as_algo}: {exc}") from exc
    missing = []
    if resolved.layer is None:
        missing.append(f"--layer ({' | '.join(ACTION_LAYERS)}: where it acts)")
    if resolved.algo is None and not known:
        missing.append(f"--algo ({' | '.join(SB3_ALGOS)}; its saved data does not tell)")
    if missing:
        raise UsageError(f"{path} has no sidecar {path.with_suffix('.json').name}: give "
                         f"{' and '.join(missing)}, or write the sidecar (docs/sidecar.md)")
    algo_from = origin
    if resolved.algo is None:
        resolved, algo_from = dataclasses.replace(resolved, algo=known[0]), "the zip's saved data"
    elif known and resolved.algo not in known:
        raise UsageError(f"policy {path}: algo {resolved.algo} ({origin}), but its saved data is that of a "
                         f"{' or '.join(known)} model")
    kwargs = _env_kwargs(resolved)
    try:
        env = make_vec_env(1, **kwargs)  # checks the settings; the spaces the model must have
    except (FormationEnvError, TypeError, ValueError) as exc:
        raise UsageError(f"{origin}: {exc}") from exc
    try:
        model = algo_class(resolved.algo).load(path, device="cpu")
    except Exception as exc:  # whatever a truncated, corrupt or foreign zip makes SB3 raise
        raise UsageError(f"cannot load policy {path} as {resolved.algo}: "
                         f"{type(exc).__name__}: {exc}") from exc
    _check_spaces(model, env, path, resolved.layer, origin)
    if resolved.layer == "residual":  # the values in force, defaults included, for the record
        kwargs.update(residual_base=env.core.residual_base, residual_scale=env.core.residual_scale.tolist())
    source = {"path": display_path(path), "algo": resolved.algo, "env": kwargs, "settings_from": origin,
              "algo_from": algo_from}
    return Method(name or path.stem, kwargs, model, source, recurrent=resolved.algo in RECURRENT_ALGOS)


def is_exported(path: Path) -> bool:
    """Whether ``path`` is a policy of ``train --backend rllib``: an exported TorchScript
    ``.pt`` or an RLlib checkpoint directory."""
    return path.suffix == ".pt" or (path.is_dir() and (path / "rllib_checkpoint.json").is_file())


def _env_kwargs(spec: PolicySpec) -> dict[str, Any]:
    kwargs: dict[str, Any] = {"action_layer": spec.layer}
    if spec.layer == "residual":
        kwargs.update({k: getattr(spec, k) for k in _RESIDUAL_ONLY if getattr(spec, k) is not None})
    if spec.obs_history:
        kwargs["obs_history"] = spec.obs_history
    if spec.num_robots and spec.num_robots != 3:
        kwargs["num_robots"] = spec.num_robots
    return kwargs


def _load_exported(path: Path, name: str | None, given: PolicySpec) -> Method:
    """A ``train --backend rllib`` policy: the sidecar beside it (``final_model.json``,
    ``checkpoint.json``) is required, as it alone says where the policy acts."""
    if not path.exists():
        raise UsageError(f"no policy {str(path)!r}")
    if not path.with_suffix(".json").is_file():
        raise UsageError(f"{path} has no sidecar {path.with_suffix('.json').name} (written by formation-env "
                         "train --backend rllib beside its policy)")
    resolved, origin = _resolve(path, given)
    kwargs = _env_kwargs(resolved)
    try:
        env = make_vec_env(1, **kwargs)
    except (FormationEnvError, TypeError, ValueError) as exc:
        raise UsageError(f"{origin}: {exc}") from exc
    from agents.exported import load_torch_policy

    try:
        model = load_torch_policy(path)
    except FormationEnvError:
        raise
    except Exception as exc:  # a truncated or foreign file: whatever torch / RLlib raise
        raise UsageError(f"cannot load policy {path}: {type(exc).__name__}: {exc}") from exc
    _check_spaces(model, env, path, resolved.layer, origin)
    if resolved.layer == "residual":
        kwargs.update(residual_base=env.core.residual_base, residual_scale=env.core.residual_scale.tolist())
    kind = "rllib checkpoint" if path.is_dir() else "exported torch policy"
    source = {"path": display_path(path), "algo": resolved.algo, "kind": kind, "env": kwargs,
              "settings_from": origin}
    return Method(name or (path.parent.name if path.is_dir() else path.stem), kwargs, model, source)


_PROJECT = Path(__file__).resolve().parents[1]


def display_path(path: Path) -> str:
    """``path`` as recorded in results: relative to the project for the shipped policies (so
    a benchmark's JSON does not depend on where the repository was cloned), else as given."""
    try:
        return str(Path(path).resolve().relative_to(_PROJECT))
    except ValueError:
        return str(path)


def paired_differences(own: Mapping[str, np.ndarray], reference: Mapping[str, np.ndarray],
                       metrics: tuple[str, ...] = PAIRED_METRICS) -> dict[str, dict[str, float]]:
    """Mean and 95 % half-width of the per-seed differences own - reference of each metric
    (both from :func:`rollout` on the same seeds): the pairing removes the seed-to-seed
    spread that dominates the unpaired intervals."""
    out = {}
    for m in metrics:
        a, b = np.asarray(own[m], np.float64), np.asarray(reference[m], np.float64)
        if a.shape != b.shape:
            raise ValueError(f"{m}: {a.shape} values against {b.shape}; paired runs have the same seeds")
        out[m] = dict(zip(("mean", "ci95"), mean_ci95(a - b), strict=True))
    return out


def rollout(method: Method, scenario: str, num_seeds: int = 20, seed0: int = TEST_SEED0,
            record: bool = False, noise_method: str | None = None) -> dict[str, Any]:
    """Per-seed metrics (arrays (num_seeds,)) of one method on one scenario.

    Returns METRICS arrays, ``failure`` (bool array: collision or divergence), ``return``
    (the formation's mean over its robots of their episode returns: the mean of these is
    SB3's mean slot return), ``length`` (steps), and with ``record`` the first episode of
    formation 0 as ``run``: a :class:`baselines.reproduce.Run` (t, q, q_des, q_err, robot
    positions, v, v_ref; the measured signals; the compensator's estimates theta_hat, if it
    has a model, and the robots' true theta), which :mod:`baselines.figures` draws as the
    paper's Fig. 3. ``noise_method``: the sensor noise's generator (None: the env's default);
    an evaluation setting, not the policy's, so every method of a comparison gets the same.
    """
    noise = {} if noise_method is None else {"noise_method": noise_method}
    venv = make_vec_env(num_seeds, scenario=scenario, **{**method.env_kwargs, **noise})
    venv.seed(seed0)
    obs = venv.reset()
    n = num_seeds
    robots = venv.num_envs // n  # slot robots * k + i is robot i of formation k
    done_once = np.zeros(n, bool)
    out: dict[str, np.ndarray] = {m: np.zeros(n) for m in METRICS}
    failure = np.zeros(n, bool)
    returns, lengths = np.zeros(n), np.zeros(n, np.int64)
    trace: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "q", "q_des", "q_err", "pose", "velocity",
                                                          "v_ref")}
    estimates: dict[str, list[np.ndarray]] = {"theta_hat": [], "theta": []}
    method.reset_state()
    starts = np.ones(venv.num_envs, dtype=bool)  # every slot's episode begins
    while not done_once.all():
        if record and not done_once[0]:
            s = venv.core.signals
            for key, values in trace.items():
                values.append(np.array(s[key][0]))
            theta_hat = venv.core.theta_hat
            if theta_hat is not None:  # (at t: the estimates the next step compensates with)
                estimates["theta_hat"].append(theta_hat[0])
            estimates["theta"].append(venv.core.sim.theta[0])
        obs, rewards, dones, infos = venv.step(method.act(obs, starts))
        starts = dones  # an auto-reset slot's next observation begins its episode
        if record and not done_once[0]:
            trace["v_ref"][-1] = np.array(venv.core.signals["v_ref"][0])  # what this step applied
        running = ~done_once
        returns[running] += rewards.reshape(n, robots).mean(axis=1)[running]
        lengths[running] += 1
        for k in np.flatnonzero(dones[::robots] & ~done_once):
            info = infos[robots * k]
            for m in METRICS:
                out[m][k] = info["episode_metrics"][m]
            failure[k] = not info["TimeLimit.truncated"]
            done_once[k] = True
    result: dict[str, Any] = {**out, "failure": failure, "return": returns, "length": lengths}
    if record:
        from baselines.reproduce import Run

        series = {k: np.array(v) for k, v in trace.items()}
        result["run"] = Run(method.name, series["t"], series["q"], series["q_des"], series["q_err"],
                            series["pose"][:, :, :2].reshape(len(series["pose"]), -1), series["velocity"],
                            series["v_ref"],
                            np.array(estimates["theta_hat"]) if estimates["theta_hat"] else None,
                            {m: float(out[m][0]) for m in METRICS}, np.array(estimates["theta"]))
    return result
