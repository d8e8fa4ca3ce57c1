"""Train a learned compensation layer (or an agent at the planning or control layer) with
Stable-Baselines3.

    formation-env train --algo ppo --layer residual [--timesteps N] [--seed S] [--out DIR]
                        [--config FILE.json] [--num-envs N] [--eval-every N] [--scenario NAME]
                        [--residual-base B] [--residual-scale U W] [--overwrite] [--progress]
                        [--backend rllib [--num-env-runners K] [--address ADDR]]

The policy is shared by the three robots (each robot one VecEnv slot, see
formation_env.envs.sb3). It trains on the ``train`` scenario (random trajectories and shapes,
theta +-40 %, payloads, noise; ``--scenario`` for another) and is validated on fixed
episodes of the same scenario with seeds of its own (from 500,000): at step 0 (the
untrained policy), every ``--eval-every`` robot-slot steps and on the final model, each
printed as ``eval @ T: mean return R; IAE_P+IAE_S E``. The held-out test seeds are never
used here. The budget is rounded up to whole SB3 collection rounds (SB3 stops only between
them), so the run, the progress bar and the records end at the same step.
Outputs in DIR (a new or empty directory; ``--overwrite`` empties a used one, so two runs
never mix): ``best_model.zip`` (best validation return; the final model if no validation
gave a finite one, as its sidecar says), ``final_model.zip``, ``checkpoints/``, TensorBoard
logs (``tb/``), ``evaluations.npz``, and beside every model (checkpoints too) its sidecar
JSON (docs/sidecar.md: algorithm, layer and env settings, command, config, versions, the
model's timesteps, the validations so far), written just before its zip, so that any model
of the run can be evaluated. Every file is written atomically. Ctrl-C stops cleanly: the
model so far is saved as ``final_model.zip`` (sidecar ``"interrupted": true``), exit 130.

``--backend rllib``: the same config through Ray RLlib's PPO instead (the ``ray`` extra;
outputs and the settings mapping: :mod:`agents.rllib_train`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.models import SB3_ALGOS, SIDECAR_FORMAT, algo_class, check_choice, policy_name
from agents.runs import (
    ALGO_DEFAULTS,
    LAYERS,
    VALIDATION_SEED,
    TrainConfig,
    TrainingInterrupted,
    check_run_dir,
    empty_run_dir,
    sidecar,
    sigterm_as_interrupt,
    validate,
)
from formation_env.cli import (
    MAX_COUNT,
    UsageError,
    at_least,
    command_parser,
    positive_number,
    read_json_object,
)
from formation_env.errors import ConfigError, FormationEnvError
from formation_env.files import atomic_path, atomic_write_json, finite_or_none
from formation_env.sim.constants import NOISE_METHODS

__all__ = ["SB3_ALGOS", "SIDECAR_FORMAT", "VALIDATION_SEED", "TrainConfig", "TrainingInterrupted",
           "algo_class", "check_choice", "main", "train"]

def save_model(model: Any, path: Path) -> None:
    """``model.save(path)`` atomically."""
    with atomic_path(path) as tmp:
        model.save(tmp)


class _Sidecars:
    """The run's record and its validations so far; writes each model's sidecar
    (docs/sidecar.md) beside its zip."""

    def __init__(self, record: dict[str, Any]) -> None:
        self.record = record
        self.evaluations: list[dict[str, Any]] = []

    def write(self, path: Path, kind: str, timesteps: int, **extra: Any) -> None:
        """The sidecar of the model at ``path`` (``kind``: best, final or checkpoint)."""
        atomic_write_json(path.with_suffix(".json"), {
            **self.record, "model": {"kind": kind, "timesteps": int(timesteps)},
            "evaluations": list(self.evaluations), **extra})

    def save(self, model: Any, path: Path, kind: str, **extra: Any) -> None:
        """The sidecar, then the zip (each atomically): a zip never lacks its sidecar."""
        self.write(path, kind, model.num_timesteps, **extra)
        save_model(model, path)


def _monitored(venv: Any) -> Any:
    """``venv`` with SB3's episode statistics: a VecMonitor unless it reports them itself
    (then a VecMonitor would only warn that it overwrites them)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import VecMonitor

    return venv if venv.env_is_wrapped(Monitor)[0] else VecMonitor(venv)


def _round_size(model: Any) -> int:
    """Slot steps of one SB3 collection round of ``model``: learn() checks its budget only
    between rounds (n_steps per slot on-policy, train_freq steps per slot off-policy; a
    train_freq in episodes has no fixed size: one slot step)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.type_aliases import TrainFrequencyUnit

    if isinstance(model, OnPolicyAlgorithm):
        return model.n_steps * model.n_envs
    freq = model.train_freq
    return model.n_envs * (freq.frequency if freq.unit == TrainFrequencyUnit.STEP else 1)


class _Periodic:
    """Mixin of the callbacks below: ``fire()`` at the first collection round that starts
    past every ``every`` slot steps, and at the end of training. A round starts after SB3's
    update from the previous one, so the model fired on at T timesteps has learnt from all T
    (SB3's own EvalCallback fires mid-round, on the policy before that round's update)."""

    every: int
    next: int
    model: Any

    def fire(self) -> None:
        raise NotImplementedError

    def _on_rollout_start(self) -> None:
        steps = self.model.num_timesteps
        if steps >= self.next:
            self.next = (steps // self.every + 1) * self.every
            self.fire()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.fire()


def _callbacks(cfg: TrainConfig, out: Path, sidecars: _Sidecars, budget: int,
               log: Callable[[str], None]) -> list:
    """The validation (best model, evaluations.npz, the sidecars' "evaluations") and the
    checkpoints, every file written atomically."""
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    class Validation(_Periodic, BaseCallback):
        """The same validation episodes every time (seeds from VALIDATION_SEED), so the best
        model is picked by policy, not by how hard that evaluation's episodes happened to be.
        Runs at step 0 too: the untrained policy is the reference every later one must beat."""

        def __init__(self) -> None:
            super().__init__()
            self.every = self.next = cfg.eval_every
            self.best_saved: tuple[float, int] | None = None  # (mean return, timesteps) of best_model.zip
            self.per_seed: dict[str, list] = {"timesteps": [], "results": [], "ep_lengths": [], "IAE_P": [],
                                              "IAE_S": []}

        def _on_training_start(self) -> None:
            self.fire()

        def fire(self) -> None:
            steps = int(self.model.num_timesteps)  # self.num_timesteps is only updated by steps
            runs, entry = validate(cfg, self.model, steps)
            reward, iae_p, iae_s = (float(np.mean(runs[k])) for k in ("return", "IAE_P", "IAE_S"))
            sidecars.evaluations.append(entry)
            values = {"timesteps": steps, "results": runs["return"], "ep_lengths": runs["length"],
                      "IAE_P": runs["IAE_P"], "IAE_S": runs["IAE_S"]}
            for key, value in values.items():
                self.per_seed[key].append(value)
            with atomic_path(out / "evaluations.npz") as tmp:  # EvalCallback's keys, and the IAEs
                np.savez(tmp, **{k: np.array(v) for k, v in self.per_seed.items()})
            best = math.isfinite(reward) and (self.best_saved is None or reward > self.best_saved[0])
            if best:
                sidecars.save(self.model, out / "best_model.zip", "best")
                self.best_saved = (reward, steps)
            for key, value in (("mean_reward", reward), ("IAE_P", iae_p), ("IAE_S", iae_s)):
                self.logger.record(f"eval/{key}", value)
            self.logger.dump(steps)
            log(f"eval @ {steps}: mean return {reward:.4g}; IAE_P+IAE_S {iae_p + iae_s:.4g} "
                f"(IAE_P {iae_p:.4g}, IAE_S {iae_s:.4g}; {cfg.eval_episodes} validation seed"
                f"{'s' if cfg.eval_episodes > 1 else ''})"
                + (", best so far" if best else ""))

    class Checkpoints(_Periodic, BaseCallback):
        """CheckpointCallback's files (PREFIX_N_steps.zip), each with its sidecar."""

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = self.next = every

        def fire(self) -> None:
            (out / "checkpoints").mkdir(exist_ok=True)
            name = f"{cfg.algo}_{cfg.layer}_{self.model.num_timesteps}_steps.zip"
            sidecars.save(self.model, out / "checkpoints" / name, "checkpoint")

    callbacks: list = [Validation()]
    if cfg.checkpoints:
        callbacks.append(Checkpoints(max(1, budget // cfg.checkpoints)))
    return callbacks


def train(cfg: TrainConfig, out: Path, command: list[str] | None = None, progress: bool = False,
          overwrite: bool = False, log: Callable[[str], None] | None = None) -> Path:
    """Run one training; returns the path of the best model zip.

    The config (types, ranges, SB3 arguments), the env settings, the algorithm's arguments
    and ``out`` (new or empty; with ``overwrite`` emptied) are all checked before anything
    is written: ConfigError / UsageError. ``log`` gets the validation lines (and the note
    of a rounded budget); None: silent. On Ctrl-C the model so far is saved with its
    sidecar and :class:`TrainingInterrupted` raised.
    """
    import torch

    from formation_env.envs.sb3 import make_vec_env

    log = log or (lambda line: None)
    cfg = cfg.validated()
    check_run_dir(out, overwrite)
    try:
        venv = _monitored(make_vec_env(cfg.num_envs, **cfg.env_kwargs()))
    except (FormationEnvError, ValueError) as exc:
        raise ConfigError(f"env settings rejected: {exc}") from exc
    kwargs = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    cls = algo_class(cfg.algo)
    torch.set_num_threads(cfg.torch_threads)
    try:  # SB3 checks values (types, batch sizes) here; nothing is written before learn()
        # a copy: SB3 edits policy_kwargs in place (SAC adds use_sde), which would change
        # ALGO_DEFAULTS for the next run and the record below
        model = cls(policy_name(cfg.algo), venv, seed=cfg.seed, device="cpu", verbose=0,
                    tensorboard_log=str(out / "tb"), **copy.deepcopy(kwargs))
    except (TypeError, ValueError, AssertionError) as exc:
        raise ConfigError(f"algo_kwargs rejected by {cls.__name__}: {type(exc).__name__}: {exc}") from exc
    size = _round_size(model)
    budget = -(-cfg.timesteps // size) * size
    if budget != cfg.timesteps:
        log(f"timesteps {cfg.timesteps} rounded up to {budget}: whole SB3 collection rounds of {size} "
            "slot steps (it stops only between them)")
    empty_run_dir(out, overwrite)
    sidecars = _Sidecars(sidecar(cfg, command or [], {
        # the defaults as they were for this run, so the record survives a change of defaults
        "resolved": {"algo_kwargs": kwargs, "reward": dataclasses.asdict(cfg.env_kwargs()["reward"])}}))
    callbacks = _callbacks(cfg, out, sidecars, budget, log)
    start = time.perf_counter()
    interrupted = False
    try:
        with sigterm_as_interrupt():  # a cluster scheduler's stop is a Ctrl-C too
            model.learn(budget, callback=callbacks, progress_bar=progress,
                        tb_log_name=f"{cfg.algo}_{cfg.layer}")
    except KeyboardInterrupt:
        interrupted = True  # keep what was learnt: saved below, then re-raised
    minutes = (time.perf_counter() - start) / 60
    final, best = out / "final_model.zip", out / "best_model.zip"
    validation = callbacks[0]
    if validation.best_saved is None:
        ran = "no evaluation ran" if not sidecars.evaluations else "no finite evaluation return"
        best_reward, best_steps, source = None, model.num_timesteps, f"final ({ran})"
    else:
        best_reward, best_steps = validation.best_saved
        source = f"evaluation at {best_steps} timesteps"
    run = {"train_minutes": round(minutes, 2), "timesteps_done": int(model.num_timesteps),
           "interrupted": interrupted, "best_mean_reward": finite_or_none(best_reward),
           "best_model_source": source}
    sidecars.save(model, final, "final", **run)
    if validation.best_saved is None:  # deliberately, into the fresh directory, and said so
        sidecars.save(model, best, "best", **run)
    else:  # the zip is the one saved at its evaluation; its sidecar now has the run's summary
        sidecars.write(best, "best", best_steps, **run)
    if interrupted:
        raise TrainingInterrupted(final, int(model.num_timesteps))
    return best


#: The flags that override --config fields (TrainConfig field names).
_FLAGS = ("algo", "layer", "timesteps", "num_envs", "seed", "eval_every", "scenario", "residual_base",
          "residual_scale", "obs_history", "noise_method", "num_robots")


def main(argv: list[str] | None = None) -> int:
    from formation_env.compensation import COMPENSATORS
    from formation_env.envs.scenarios import SCENARIOS

    argv = sys.argv[1:] if argv is None else list(argv)
    d = TrainConfig()
    p = command_parser("formation-env train", __doc__.split("\n")[0])
    from_config = "(default: the --config value, else {})"
    p.add_argument("--algo", choices=sorted(ALGO_DEFAULTS), default=argparse.SUPPRESS,
                   help=from_config.format(d.algo))
    p.add_argument("--layer", choices=LAYERS, default=argparse.SUPPRESS, help=from_config.format(d.layer))
    p.add_argument("--timesteps", type=at_least(1), default=argparse.SUPPRESS,
                   help="robot-slot steps, rounded up to whole SB3 collection rounds "
                   + from_config.format(d.timesteps))
    p.add_argument("--num-envs", type=at_least(1, below=MAX_COUNT + 1), default=argparse.SUPPRESS,
                   help="formations per VecEnv " + from_config.format(d.num_envs))
    p.add_argument("--seed", type=at_least(0, below=2**32), default=argparse.SUPPRESS,
                   help=from_config.format(d.seed))
    p.add_argument("--eval-every", type=at_least(1), default=argparse.SUPPRESS, metavar="N",
                   help="validate every N robot-slot steps, besides at step 0 and at the end "
                   + from_config.format(d.eval_every))
    p.add_argument("--scenario", choices=list(SCENARIOS), default=argparse.SUPPRESS,
                   help="training and validation scenario (the test_* ones are the benchmark's held-out "
                   "scenarios) " + from_config.format(d.scenario))
    p.add_argument("--residual-base", choices=COMPENSATORS, default=argparse.SUPPRESS,
                   help="--layer residual: the compensator under it " + from_config.format(d.residual_base))
    p.add_argument("--residual-scale", type=positive_number, nargs=2, metavar=("U", "W"),
                   default=argparse.SUPPRESS,
                   help="--layer residual: residual [m/s, rad/s] at |a| = 1 "
                   + from_config.format(" ".join(map(str, d.residual_scale))))
    p.add_argument("--obs-history", type=at_least(0, below=MAX_COUNT + 1), default=argparse.SUPPRESS,
                   metavar="H", help="past steps of each robot's velocity, action and v_d in its observation "
                   + from_config.format(d.obs_history))
    p.add_argument("--num-robots", type=at_least(3, below=MAX_COUNT + 1), default=argparse.SUPPRESS,
                   metavar="R", help=from_config.format(d.num_robots) + "; robots per formation (R > 3: "
                   "robots 4..R hold places in the leading triangle's frame, README \"n robots\")")
    p.add_argument("--noise-method", choices=NOISE_METHODS, default=argparse.SUPPRESS,
                   help="the sensor noise's generator (box-muller: the default until commit 598ff52, to "
                   "reproduce earlier runs' numbers) " + from_config.format(d.noise_method))
    p.add_argument("--config", type=Path, default=argparse.SUPPRESS,
                   help="JSON object of TrainConfig fields (default: none)")
    p.add_argument("--out", type=Path, default=argparse.SUPPRESS,
                   help="output directory, new or empty (default: runs/ALGO_LAYER_sSEED)")
    p.add_argument("--overwrite", action="store_true", help="delete the contents of a non-empty --out first")
    p.add_argument("--progress", action="store_true", help="show a progress bar (tqdm, rich)")
    p.add_argument("--backend", choices=("sb3", "rllib"), default="sb3",
                   help="sb3 (default) or rllib: PPO through Ray RLlib (ray extra; agents/rllib_train.py)")
    p.add_argument("--num-env-runners", type=at_least(0, below=MAX_COUNT + 1), default=argparse.SUPPRESS,
                   metavar="K", help="--backend rllib: remote env runners sampling in parallel (default 1)")
    p.add_argument("--address", default=argparse.SUPPRESS,
                   help="--backend rllib: the Ray cluster to join (ray start --head prints it; default: a "
                   "local Ray for this run)")
    args = p.parse_args(argv)
    rllib_only = [f for f, n in (("--num-env-runners", "num_env_runners"), ("--address", "address"))
                  if hasattr(args, n)]
    if rllib_only and args.backend != "rllib":
        raise UsageError(f"{' and '.join(rllib_only)}: for --backend rllib only")
    if args.backend == "rllib" and args.progress:
        raise UsageError("--progress: for --backend sb3 only (RLlib reports per training iteration)")
    config = getattr(args, "config", None)
    data = read_json_object(config, "--config") if config else {}
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(TrainConfig)})
    if unknown:
        raise UsageError(f"--config {config}: unknown key(s) {', '.join(unknown)}")
    overrides = {n: getattr(args, n) for n in _FLAGS if hasattr(args, n)}
    try:
        cfg = TrainConfig(**{**data, **overrides}).validated()
    except ConfigError as exc:  # argparse checked the flags and the defaults are valid: the file is at fault
        raise UsageError(f"--config {config}: {exc}" if config else str(exc)) from exc
    residual_flags = [f"--{n.replace('_', '-')}" for n in ("residual_base", "residual_scale")
                      if n in overrides]
    if residual_flags and cfg.layer != "residual":
        raise UsageError(f"{' and '.join(residual_flags)}: for --layer residual only, not {cfg.layer}")
    out = getattr(args, "out", None) or Path("runs") / f"{cfg.algo}_{cfg.layer}_s{cfg.seed}"
    try:
        if args.backend == "rllib":
            from agents.rllib_train import train_rllib

            export = train_rllib(cfg, out, argv, num_env_runners=getattr(args, "num_env_runners", 1),
                                 address=getattr(args, "address", None), overwrite=args.overwrite, log=print)
            print(f"policy: {export} (sidecar {export.with_suffix('.json')}); RLlib checkpoint: "
                  f"{export.parent / 'checkpoint'}")
            return 0
        best = train(cfg, out, argv, progress=args.progress, overwrite=args.overwrite, log=print)
    except TrainingInterrupted as stop:
        print(f"formation-env train: interrupted after {stop.timesteps} of {cfg.timesteps} timesteps; final "
              f"model saved to {stop.final} (sidecar {stop.final.with_suffix('.json')})", file=sys.stderr)
        return 130
    print(f"best model: {best} (sidecar {best.with_suffix('.json')})")
    return 0
