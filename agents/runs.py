"""A training run's configuration (:class:`TrainConfig`, the algorithms' defaults), its
record (the sidecar written beside each model, docs/sidecar.md) and its output directory:
what every trainer shares (``agents.train`` for SB3, ``agents.rllib_train`` for RLlib)."""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import platform
import shlex
import shutil
import signal
import subprocess
import threading
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.models import RECURRENT_ALGOS, SIDECAR_FORMAT, algo_class, check_choice, policy_name
from formation_env.cli import UsageError, check_output_dir
from formation_env.errors import ConfigError
from formation_env.files import finite_or_none
from formation_env.sim.constants import DEFAULT_NOISE_METHOD, NOISE_METHODS
from formation_env.validation import config_int, config_real

__all__ = ["ALGO_DEFAULTS", "LAYERS", "VALIDATION_SEED", "TrainConfig", "TrainingInterrupted",
           "check_run_dir", "empty_run_dir", "sidecar", "sigterm_as_interrupt", "validate"]

VALIDATION_SEED = 500_000  # validation episodes; tests use >= 10**6, training 0..
LAYERS = ("compensation", "residual", "planning", "control")
#: TrainConfig's integer fields and their minimum (checkpoints 0: none).
_COUNTS = {"timesteps": 1, "num_envs": 1, "seed": 0, "eval_every": 1, "eval_episodes": 1,
           "checkpoints": 0, "torch_threads": 1, "obs_history": 0, "num_robots": 3}
#: SB3 arguments train() sets itself (from the config's own fields, or fixed).
_SET_BY_TRAIN = frozenset({"policy", "env", "seed", "device", "verbose", "tensorboard_log",
                           "_init_setup_model"})


def _check_keywords(label: str, given: dict[str, Any], func: Callable, owner: str,
                    reserved: Collection[str] = ()) -> None:
    """ConfigError unless every key of ``given`` is a keyword argument of ``func``."""
    params = inspect.signature(func).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return  # takes anything
    known = [n for n in params if n != "self" and n not in reserved]
    taken = sorted(set(given) & set(reserved))
    if taken:
        raise ConfigError(f"{label}: {', '.join(taken)} set by formation-env train, not here")
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ConfigError(f"{label}: {owner} has no argument(s) {', '.join(unknown)}; "
                          f"known: {', '.join(known)}")


@dataclass
class TrainConfig:
    """Everything a training run depends on (written to the sidecar)."""

    algo: str = "ppo"
    layer: str = "residual"
    timesteps: int = 3_000_000  # robot-slot steps (3 per formation step)
    num_envs: int = 16  # formations per VecEnv (48 slots)
    seed: int = 0
    scenario: str = "train"
    residual_base: str = "adaptive"
    residual_scale: tuple[float, float] = (0.2, 0.5)
    obs_history: int = 0  # past steps of each robot's dynamic fields in its observation (the env's)
    num_robots: int = 3  # robots per formation (the env's num_robots; R slots per formation)
    # the sensor noise's generator (the env's noise_method). Sidecars written before it
    # existed (versions.git_commit before 155c2e5) lack it: those runs drew Box-Muller noise.
    noise_method: str = DEFAULT_NOISE_METHOD
    eval_every: int = 100_000  # slot steps
    eval_episodes: int = 8  # formations per evaluation
    checkpoints: int = 4  # evenly spaced over the run; 0: none
    torch_threads: int = 1
    # RewardWeights overrides. Default: velocity tracking weighted 1.0 (not the env's 0.1):
    # the compensation layer's job is tracking v_d, and with 0.1 a 3M-step residual run
    # did not beat its untrained start on the validation seeds (7.675 vs 7.668 IAE_P+IAE_S).
    reward: dict[str, float] = field(default_factory=lambda: {"velocity": 1.0})
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    def env_kwargs(self) -> dict[str, Any]:
        from formation_env.envs.core import RewardWeights

        kw: dict[str, Any] = {"scenario": self.scenario, "action_layer": self.layer,
                              "reward": RewardWeights(**self.reward)}
        if self.layer == "residual":
            kw.update(residual_base=self.residual_base, residual_scale=tuple(self.residual_scale))
        if self.obs_history:  # absent at 0, as in every sidecar written before it existed
            kw["obs_history"] = self.obs_history
        if self.num_robots != 3:  # likewise absent at the paper's 3
            kw["num_robots"] = self.num_robots
        kw["noise_method"] = self.noise_method
        return kw

    def validated(self) -> TrainConfig:
        """This config with its counts as ints, or ConfigError naming the first field of a
        wrong type or out of range (unknown reward keys and SB3 arguments included)."""
        from formation_env.compensation import COMPENSATORS
        from formation_env.envs.core import RewardWeights
        from formation_env.envs.scenarios import SCENARIOS

        for name, known in (("algo", ALGO_DEFAULTS), ("layer", LAYERS), ("scenario", SCENARIOS),
                            ("residual_base", COMPENSATORS), ("noise_method", NOISE_METHODS)):
            check_choice(name, getattr(self, name), known)
        counts = {name: config_int(getattr(self, name), name, low=low) for name, low in _COUNTS.items()}
        if counts["seed"] >= 2**32:  # SB3 seeds numpy's global generator with it
            raise ConfigError(f"seed must be < 2**32, got {self.seed}")
        scale = self.residual_scale
        if not isinstance(scale, (list, tuple)) or len(scale) != 2:
            raise ConfigError(f"residual_scale must be 2 numbers [m/s, rad/s], got {scale!r}")
        scale = tuple(config_real(v, f"residual_scale[{i}]", low=0.0, strict=True)
                      for i, v in enumerate(scale))
        weights = [f.name for f in dataclasses.fields(RewardWeights)]
        if not isinstance(self.reward, dict):
            raise ConfigError(f"reward must be an object of RewardWeights fields ({', '.join(weights)}), "
                              f"got {type(self.reward).__name__} {self.reward!r}")
        unknown = sorted(set(self.reward) - set(weights))
        if unknown:
            raise ConfigError(f"unknown reward key(s) {', '.join(unknown)}; known: {', '.join(weights)}")
        reward = {k: config_real(v, f"reward.{k}", low=0.0) for k, v in self.reward.items()}
        cls = algo_class(self.algo)
        if not isinstance(self.algo_kwargs, dict):
            raise ConfigError(f"algo_kwargs must be an object of {cls.__name__} arguments, "
                              f"got {type(self.algo_kwargs).__name__} {self.algo_kwargs!r}")
        _check_keywords("algo_kwargs", self.algo_kwargs, cls.__init__, cls.__name__, _SET_BY_TRAIN)
        policy_kwargs = self.algo_kwargs.get("policy_kwargs", {})
        if not isinstance(policy_kwargs, dict):
            raise ConfigError(f"algo_kwargs.policy_kwargs must be an object, got {policy_kwargs!r}")
        policy = cls.policy_aliases[policy_name(self.algo)]
        _check_keywords("algo_kwargs.policy_kwargs", policy_kwargs, policy.__init__, policy.__name__,
                        ("observation_space", "action_space", "lr_schedule"))
        return dataclasses.replace(self, residual_scale=scale, reward=reward, **counts)


#: Defaults per algorithm. PPO: a small initial std (log_std -1, std 0.37 of the action
#: range) so that the untrained residual starts near the base controller (residual policy
#: learning starts from the base; SB3 already initialises the mean head near 0), gamma 0.95
#: (a 2 s horizon for a velocity-tracking layer), 2 x 64 tanh layers.
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 256, "batch_size": 1536, "n_epochs": 5, "learning_rate": 3e-4,
            "gamma": 0.95, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
            "policy_kwargs": {"log_std_init": -1.0, "net_arch": [64, 64]}},
    "sac": {"learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.95,
            "train_freq": 1, "gradient_steps": 1, "learning_starts": 5_000,
            "policy_kwargs": {"log_std_init": -1.0, "net_arch": [64, 64]}},
    # PPO's settings around one 64-unit LSTM (the actor's; the critic is an MLP: half the
    # recurrent cost), so the two differ only in the memory
    "recurrent_ppo": {"n_steps": 256, "batch_size": 1536, "n_epochs": 5, "learning_rate": 3e-4,
                      "gamma": 0.95, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
                      "policy_kwargs": {"log_std_init": -1.0, "net_arch": [64], "lstm_hidden_size": 64,
                                        "enable_critic_lstm": False}},
}


def _versions() -> dict[str, Any]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    import formation_env

    out = {"python": platform.python_version(), "formation_env": formation_env.__version__,
           "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
           "numpy": numpy.__version__, "gymnasium": gymnasium.__version__}
    return {**out, **git_state(Path(__file__).resolve().parent)}


def git_state(directory: Path) -> dict[str, Any]:
    """``git_commit`` (HEAD) and ``git_dirty`` (tracked files differ from it: the run's code
    is not that commit's) of the checkout holding ``directory``; {} outside one."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, cwd=directory,
                              check=True).stdout.strip()

    try:
        return {"git_commit": git("rev-parse", "HEAD"),
                "git_dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}
    except (OSError, subprocess.CalledProcessError):
        return {}


def sidecar(cfg: TrainConfig, command: list[str], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The run's record written beside each of its models: format, command, config,
    versions, seed (and ``extra``); :class:`_Sidecars` adds each model's own fields."""
    return {"format": SIDECAR_FORMAT, "command": "formation-env train " + shlex.join(command),
            "config": dataclasses.asdict(cfg), "versions": _versions(), "seed": cfg.seed, **(extra or {})}



def check_run_dir(out: Path, overwrite: bool) -> None:
    """UsageError unless ``out`` can be a fresh run directory (with ``overwrite``: emptied)."""
    check_output_dir(out, "--out")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not overwrite:
        raise UsageError(f"--out {out} is not empty; pass --overwrite to delete its contents first, "
                         "or choose another directory (two runs' models, checkpoints and logs would mix)")
    target, here = out.resolve(), Path.cwd().resolve()
    if target == Path.home().resolve() or target in (here, *here.parents):
        raise UsageError(f"--overwrite would empty {out}: the current directory, a parent of it or "
                         "the home directory; give the run its own directory")


def empty_run_dir(out: Path, overwrite: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for child in out.iterdir() if overwrite else ():
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during a training run; the model so far was saved as ``final`` (with its sidecar)."""

    def __init__(self, final: Path, timesteps: int) -> None:
        super().__init__(f"interrupted after {timesteps} timesteps; final model saved to {final}")
        self.final, self.timesteps = final, timesteps


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt while training (main thread only, where Python
    delivers signals), so ``kill`` or a scheduler's stop saves the model as Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def validate(cfg: TrainConfig, model: Any, timesteps: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The validation of ``model`` (anything with SB3's ``predict``): ``cfg.eval_episodes``
    formations of ``cfg.scenario`` from VALIDATION_SEED, the same episodes every time, in
    ``cfg``'s env settings. Returns the per-seed rollout (agents.evaluation.rollout) and the
    sidecar's "evaluations" entry at ``timesteps`` (docs/sidecar.md)."""
    import numpy as np

    from agents.evaluation import Method, rollout

    env_kwargs = {k: v for k, v in cfg.env_kwargs().items() if k != "scenario"}
    method = Method("validation", env_kwargs, model, recurrent=cfg.algo in RECURRENT_ALGOS)
    runs = rollout(method, cfg.scenario, cfg.eval_episodes, VALIDATION_SEED)
    reward, iae_p, iae_s = (float(np.mean(runs[k])) for k in ("return", "IAE_P", "IAE_S"))
    return runs, {"timesteps": int(timesteps), "mean_reward": finite_or_none(reward),
                  "IAE_P": finite_or_none(iae_p), "IAE_S": finite_or_none(iae_s),
                  "failure_rate": float(np.mean(runs["failure"]))}
