"""PPO through Ray RLlib: ``formation-env train --backend rllib [--num-env-runners K]
[--address ADDR]`` (the ``ray`` extra).

The same scenarios, layers, reward and budget as the SB3 trainer (:class:`TrainConfig`:
``timesteps`` are robot-slot steps, 3 per formation step), one policy shared by the robots
(:mod:`formation_env.rllib`). SB3's PPO settings (``ALGO_DEFAULTS["ppo"]`` and the
config's ``algo_kwargs``) map onto RLlib's: ``n_steps`` x ``num_envs`` formation steps per
training batch (``train_batch_size_per_learner``, ``rollout_fragment_length = n_steps``),
``batch_size`` -> ``minibatch_size``, the ``num_envs`` formations split over the env runners
(``num_envs_per_env_runner``), ``n_epochs`` -> ``num_epochs``, ``learning_rate``
-> ``lr``, ``gamma``, ``gae_lambda`` -> ``lambda_``, ``clip_range`` -> ``clip_param``,
``ent_coef`` -> ``entropy_coeff``, ``vf_coef`` -> ``vf_loss_coeff``, ``max_grad_norm`` ->
``grad_clip``, ``policy_kwargs.net_arch`` -> ``fcnet_hiddens`` (tanh, as SB3's MlpPolicy),
``policy_kwargs.log_std_init``: RLlib's default module has no such setting, so after the
build the log-std outputs of its policy head start there (their weights 0, biases the
value) on the learner and every env runner (:func:`init_log_std`).
Any other SB3 argument is a ConfigError (it would silently not apply).

Outputs in DIR: ``checkpoint/`` (the RLlib Algorithm checkpoint: ``Algorithm.from_checkpoint``
resumes it; ``evaluate`` loads its shared module, with Ray installed) and its sidecar
``checkpoint.json``; ``final_model.pt``, the deterministic policy exported as TorchScript
(observations -> clipped mean action: only torch needed to run it; ``evaluate`` and
``benchmark --policy`` load it) and its sidecar ``final_model.json``. The validation is
the SB3 trainer's (seeds from 500,000), at step 0, after the first iteration past every
``eval_every`` robot-slot steps and at the end (printed, and in the sidecars). Ctrl-C (or
SIGTERM) cuts the running iteration short and saves the policy so far (checkpoint and
export, sidecars with ``"interrupted": true``), exit 130. With ``--address`` the run joins
that Ray cluster (``ray start --head`` / ``ray start --address``); otherwise a local Ray
starts for it and stops after.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.exported import TorchPolicy, actor, export_policy
from agents.runs import (
    ALGO_DEFAULTS,
    TrainConfig,
    TrainingInterrupted,
    check_run_dir,
    empty_run_dir,
    sidecar,
    sigterm_as_interrupt,
    validate,
)
from formation_env.errors import ConfigError
from formation_env.files import atomic_write_json

__all__ = ["CHECKPOINT_NAME", "EXPORT_NAME", "TIMERS", "per_iteration", "ppo_config", "require_ray",
           "rllib_settings", "envs_per_runner", "init_log_std", "timer_coefficients", "train_rllib"]

EXPORT_NAME = "final_model.pt"
CHECKPOINT_NAME = "checkpoint"
#: SB3 PPO argument -> RLlib PPOConfig.training argument
_TRAINING = {"learning_rate": "lr", "gamma": "gamma", "gae_lambda": "lambda_", "clip_range": "clip_param",
             "ent_coef": "entropy_coeff", "vf_coef": "vf_loss_coeff", "max_grad_norm": "grad_clip",
             "batch_size": "minibatch_size", "n_epochs": "num_epochs"}


def require_ray() -> Any:
    try:
        import ray
        import ray.rllib  # noqa: F401
    except ImportError as exc:
        raise ConfigError("--backend rllib needs Ray RLlib: pip install 'formation-env[ray]'") from exc
    return ray


def rllib_settings(cfg: TrainConfig) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """(RLlib training arguments, model config, initial log std or None) of ``cfg``; ConfigError
    for an algorithm other than PPO or an SB3 argument with no RLlib counterpart."""
    if cfg.algo != "ppo":
        raise ConfigError(f"--backend rllib trains ppo only, not {cfg.algo}")
    kwargs = {**ALGO_DEFAULTS["ppo"], **cfg.algo_kwargs}
    policy = dict(kwargs.pop("policy_kwargs", {}))
    n_steps = kwargs.pop("n_steps", 2048)
    unknown = sorted(set(kwargs) - set(_TRAINING))
    unknown += sorted(f"policy_kwargs.{k}" for k in set(policy) - {"net_arch", "log_std_init"})
    if unknown:
        raise ConfigError(f"algo_kwargs {', '.join(unknown)}: no RLlib counterpart in --backend rllib "
                          f"(mapped: n_steps, {', '.join(_TRAINING)}, policy_kwargs.net_arch)")
    training = {_TRAINING[k]: v for k, v in kwargs.items()}
    training["train_batch_size_per_learner"] = int(n_steps) * cfg.num_envs
    # RLlib counts this batch in formation (env) steps but checks the minibatch (robot
    # steps of the shared module) against it: keep the minibatch within it
    training["minibatch_size"] = min(int(training.get("minibatch_size", 128)), int(n_steps) * cfg.num_envs)
    training["rollout_fragment_length"] = int(n_steps)
    model = {"fcnet_hiddens": list(policy.get("net_arch", [64, 64])), "fcnet_activation": "tanh"}
    log_std = policy.get("log_std_init")
    return training, model, None if log_std is None else float(log_std)


def envs_per_runner(num_envs: int, num_env_runners: int) -> int:
    """Formations per env runner: ``num_envs`` split over the runners (the driver samples
    when there are none), rounded up."""
    return max(1, math.ceil(num_envs / max(1, num_env_runners)))


def init_log_std(algo: Any, value: float) -> None:
    """SB3's ``log_std_init`` on RLlib's default PPO module: the policy head's last layer
    outputs [mean (2), log std (2)]; its log-std rows get weights 0 and bias ``value``, on
    the learner's module and on every env runner's, so the first batch is sampled with it
    too (later batches get the learner's weights anyway). ConfigError if the module is not
    that shape (another RLlib version)."""
    import torch

    from formation_env.rllib import SHARED_POLICY

    def apply(modules: Any) -> None:
        head = getattr(getattr(modules[SHARED_POLICY], "pi", None), "net", None)
        last = head.mlp[-1] if head is not None and hasattr(head, "mlp") else None
        if not isinstance(last, torch.nn.Linear) or last.out_features != 4:
            raise ConfigError("policy_kwargs.log_std_init: RLlib's PPO module has not the expected "
                              "[mean, log std] head")
        with torch.no_grad():
            last.weight[2:].zero_()
            last.bias[2:].fill_(value)

    apply(algo.learner_group._learner.module)  # the local learner (num_learners = 0)
    algo.env_runner_group.foreach_env_runner(lambda runner: apply(runner.module), local_env_runner=True)


def ppo_config(cfg: TrainConfig, num_env_runners: int = 1) -> Any:
    """The RLlib PPOConfig of ``cfg`` (see the module docstring for the mapping), the env
    registered under :data:`formation_env.rllib.ENV_NAME`, seeded ``cfg.seed``."""
    require_ray()
    from ray.rllib.algorithms.ppo import PPOConfig

    from formation_env import rllib

    training, model, _ = rllib_settings(cfg)
    fragment = training.pop("rollout_fragment_length")
    rllib.register()
    return (PPOConfig()
            .environment(rllib.ENV_NAME, env_config=cfg.env_kwargs())
            # the batch's formations split over the runners, each runner stepping its share
            # as one vector env: RLlib's per-step costs (module call, connectors) are then
            # paid once per runner step, not per formation (2.7x the sampled rate at 16 on 1
            # runner, benchmarks/rllib_throughput.py)
            .env_runners(num_env_runners=num_env_runners, rollout_fragment_length=fragment,
                         num_envs_per_env_runner=envs_per_runner(cfg.num_envs, num_env_runners))
            .multi_agent(**rllib.multi_agent())
            .training(**training)
            .rl_module(model_config=model)
            .debugging(seed=cfg.seed))


#: RLlib's timers of one ``algo.train()`` (keys of ``result["timers"]``)
TIMERS = ("training_iteration", "env_runner_sampling_timer", "learner_update_timer", "synch_weights")


def timer_coefficients(algo: Any) -> dict[str, float | None]:
    """Each of :data:`TIMERS`' EMA coefficient in the algorithm's metrics logger, None for a
    timer that is not an EMA. In Ray 2.61 ``result["timers"]`` are exponential moving
    averages over the iterations (``MetricsLogger.log_time``: ``reduce="ema"``,
    ``ema_coeff=0.01``, never reset), not the iteration's own values. Private API: a
    version without it gives None (values taken as they are)."""
    out: dict[str, float | None] = {}
    for key in TIMERS:
        try:
            stats = algo.metrics._get_key(("timers", key))
        except Exception:  # another version may differ
            stats = None
        coeff = getattr(stats, "_ema_coeff", None)
        out[key] = float(coeff) if coeff is not None and getattr(stats, "_window", None) is None else None
    return out


def per_iteration(raw: dict[str, float], prev: dict[str, float], coeffs: dict[str, float | None]
                  ) -> dict[str, float]:
    """Each timer's value for the last iteration, backed out of its EMA now (``raw``) and one
    iteration before (``prev``, empty for the first: its EMA is its value):
    x_t = (ema_t - (1 - c) ema_{t-1}) / c."""
    out = {}
    for key in TIMERS:
        if key in raw:
            c = coeffs.get(key)
            out[key] = (float(raw[key]) if c is None or key not in prev
                        else (float(raw[key]) - (1.0 - c) * float(prev[key])) / c)
    return out


def train_rllib(cfg: TrainConfig, out: Path, command: list[str] | None = None, num_env_runners: int = 1,
                address: str | None = None, overwrite: bool = False,
                log: Callable[[str], None] | None = None) -> Path:
    """Run one RLlib PPO training (see the module docstring); returns the exported policy's
    path. Config, env settings and ``out`` are checked before anything is written."""
    log = log or (lambda line: None)
    cfg = cfg.validated()
    if not isinstance(num_env_runners, int) or num_env_runners < 0:
        raise ConfigError(f"num_env_runners must be an integer >= 0, got {num_env_runners!r}")
    _, _, log_std = rllib_settings(cfg)
    check_run_dir(out, overwrite)
    from formation_env.envs.sb3 import make_vec_env

    obs_dim = int(make_vec_env(1, **cfg.env_kwargs()).observation_space.shape[0])  # checks the settings
    ray = require_ray()
    config = ppo_config(cfg, num_env_runners)
    started = not ray.is_initialized()
    if started:
        # "local": a fresh Ray for this run; ray.init() without an address would join a
        # cluster started by `ray start` on this machine, unasked
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False)
    try:
        empty_run_dir(out, overwrite)
        try:
            algo = config.build_algo()
        except ValueError as exc:  # RLlib's own check of the settings
            raise ConfigError(f"RLlib rejected the settings: {exc}") from exc
        if log_std is not None:
            init_log_std(algo, log_std)
        batch = cfg.num_robots * config.train_batch_size_per_learner  # robot-slot steps per iteration
        iterations = max(1, math.ceil(cfg.timesteps / batch))
        if iterations * batch != cfg.timesteps:
            log(f"timesteps {cfg.timesteps} rounded up to {iterations * batch}: whole RLlib training "
                f"batches of {batch} robot-slot steps")
        from formation_env.rllib import SHARED_POLICY

        export = out / EXPORT_NAME

        def policy() -> TorchPolicy:  # the module as it is now, in memory
            return TorchPolicy(actor(algo.get_module(SHARED_POLICY), obs_dim), obs_dim)

        evaluations = [validate(cfg, policy(), 0)[1]]
        log(_eval_line(evaluations[-1], cfg))
        start, timers = time.perf_counter(), {"sample_s": 0.0, "learn_s": 0.0, "iteration_s": 0.0}
        steps, prev, coeffs, interrupted = 0, {}, None, False
        next_eval = cfg.eval_every
        try:
            with sigterm_as_interrupt():  # a scheduler's stop saves the run as Ctrl-C does
                for it in range(iterations):
                    t = time.perf_counter()
                    result = algo.train()
                    timers["iteration_s"] += time.perf_counter() - t
                    raw = dict(result.get("timers", {}))
                    coeffs = coeffs or timer_coefficients(algo)
                    now = per_iteration(raw, prev, coeffs)
                    prev = raw
                    timers["sample_s"] += now.get("env_runner_sampling_timer", 0.0)
                    timers["learn_s"] += now.get("learner_update_timer", 0.0)
                    steps = cfg.num_robots * int(result["env_runners"]["num_env_steps_sampled_lifetime"])
                    if steps >= next_eval and it < iterations - 1:  # (the final one follows below)
                        next_eval = (steps // cfg.eval_every + 1) * cfg.eval_every
                        evaluations.append(validate(cfg, policy(), steps)[1])
                        log(_eval_line(evaluations[-1], cfg))
        except KeyboardInterrupt:
            interrupted = True  # keep what was learnt: saved below, then re-raised
        minutes = (time.perf_counter() - start) / 60
        tmp = out / f".{CHECKPOINT_NAME}.tmp"  # whole or not at all: renamed once written
        algo.save_to_path(str(tmp.resolve()))
        if not interrupted:
            evaluations.append(validate(cfg, policy(), steps)[1])
            log(_eval_line(evaluations[-1], cfg))
        module = algo.get_module(SHARED_POLICY)
        algo.stop()
    except BaseException:
        shutil.rmtree(out / f".{CHECKPOINT_NAME}.tmp", ignore_errors=True)
        raise
    finally:
        if started:
            ray.shutdown()
    training, model, _ = rllib_settings(cfg)
    record = sidecar(cfg, command or [], {
        "backend": "rllib", "rllib": {"version": ray.__version__, "num_env_runners": num_env_runners,
                                      "address": address, "training": training, "model_config": model,
                                      "log_std_init": log_std, "iterations": iterations},
        "evaluations": evaluations, "train_minutes": round(minutes, 2), "timesteps_done": steps,
        "interrupted": interrupted,
        # the wall-clock split of algo.train() (RLlib's own timers): sampling vs the learner
        "timers": {k: round(v, 3) for k, v in timers.items()}})
    atomic_write_json(out / f"{CHECKPOINT_NAME}.json", {**record, "model": {"kind": "checkpoint",
                                                                          "timesteps": steps}})
    os.replace(out / f".{CHECKPOINT_NAME}.tmp", out / CHECKPOINT_NAME)
    # each sidecar before its model, as the SB3 trainer: a model never lacks its sidecar
    atomic_write_json(export.with_suffix(".json"), {**record, "model": {"kind": "final", "timesteps": steps}})
    export_policy(module, obs_dim, export)
    if interrupted:
        raise TrainingInterrupted(export, steps)
    return export


def _eval_line(e: dict[str, Any], cfg: TrainConfig) -> str:
    iae = (e["IAE_P"] or math.nan) + (e["IAE_S"] or math.nan)
    return (f"eval @ {e['timesteps']}: mean return {e['mean_reward'] or math.nan:.4g}; IAE_P+IAE_S {iae:.4g} "
            f"({cfg.eval_episodes} validation seed{'s' if cfg.eval_episodes > 1 else ''})")
