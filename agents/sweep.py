"""Ray Tune over seeds x hyperparameters of a trainer, one table (the ``ray`` extra).

    formation-env sweep CONFIG [--out DIR] [--overwrite] [--address ADDR] [--storage PATH]
                               [--max-concurrent K]

CONFIG is a JSON object::

    {"backend": "sb3",
     "base": {"timesteps": 1000000, "algo_kwargs": {"n_steps": 128}},
     "grid": {"algo_kwargs.learning_rate": [1e-4, 3e-4], "reward.velocity": [0.5, 1.0]},
     "seeds": [0, 1, 2]}

``backend``: ``sb3`` (default; :func:`agents.train.train`) or ``rllib`` (PPO through RLlib,
:func:`agents.rllib_train.train_rllib`, sampling inside the trial). ``base``: TrainConfig
fields, as ``train --config`` takes them (the seed excepted). ``grid``: each key a
TrainConfig field or a dotted path into a dict field (``algo_kwargs.learning_rate``,
``reward.velocity``, ``algo_kwargs.policy_kwargs.net_arch``), each value a non-empty list;
the configurations are the cartesian product, in the key order given (none: the base
alone). ``seeds``: distinct ints in [0, 2**32) (default [0, 1, 2]). The whole file, every
configuration's TrainConfig included, is checked before Ray starts: a usage error writes
nothing.

Each (configuration, seed) is one Tune trial (1 CPU) that trains into a temporary directory
and reports its validation IAE (IAE_P + IAE_S of the model the trainer returns: sb3 the
best model, at its own evaluation; rllib the final one), IAE_P, IAE_S and mean return, with
the run directory as its Tune checkpoint: Tune persists it to ``--storage`` (default
DIR/tune). Outputs in DIR (new or empty; ``--overwrite`` empties a used one):
``sweep.json`` (per configuration the mean and 95 % CI half-width over seeds, and every
seed's values; the same seeds and config give the same table), ``sweep.md`` (the table,
also printed) and the best run's policy with its sidecar (the configuration of lowest mean
IAE, in it the seed of lowest IAE): ``best_model.zip`` + ``best_model.json`` (sb3) or
``final_model.pt`` + ``final_model.json`` (rllib), which ``evaluate`` and ``benchmark
--policy`` load, and ``train_config.json``: its sidecar's ``command`` (``formation-env train
--config train_config.json``) reruns that run alone. A failed trial fails the command,
naming the trial and its error.

On a laptop: ``formation-env sweep CONFIG`` starts a new local Ray (one trial per CPU at
a time; ``--max-concurrent`` caps it), even if ``ray start`` left one running here, and
stops it after. On a cluster (every node with this
package installed, the same versions)::

    ray start --head                       # on the head node; prints its address
    ray start --address HEAD:6379          # on each worker node
    formation-env sweep CONFIG --address auto --storage /shared/path   # on the head node

``--storage`` must then be a path every node shares (NFS) or a URI (``s3://bucket/path``):
the trials write their checkpoints there and this command reads the best one back.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import itertools
import json
import logging
import os
import shlex
import shutil
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.runs import TrainConfig, check_run_dir, empty_run_dir
from agents.stats import mean_ci95
from formation_env.cli import UsageError, at_least, check_output_dir, command_parser, read_json_object
from formation_env.errors import ConfigError
from formation_env.files import atomic_path, atomic_write_json, atomic_write_text, finite_or_none

__all__ = ["BACKENDS", "FORMAT", "Sweep", "load_sweep", "main", "markdown_table", "run_sweep", "summarize"]

FORMAT = 1  # of sweep.json
BACKENDS = ("sb3", "rllib")
DEFAULT_SEEDS = (0, 1, 2)
METRICS = ("IAE", "IAE_P", "IAE_S", "mean_reward")
#: backend -> (policy file, its sidecar) in a run directory
POLICY_FILES = {"sb3": ("best_model.zip", "best_model.json"), "rllib": ("final_model.pt", "final_model.json")}
#: a trial's TrainConfig as ``train --config`` reads it, in its run and beside the best policy
TRIAL_CONFIG = "train_config.json"
_TOP_KEYS = ("backend", "base", "grid", "seeds")
_FIELDS = tuple(f.name for f in dataclasses.fields(TrainConfig))
_DICT_FIELDS = tuple(name for name in _FIELDS if isinstance(getattr(TrainConfig(), name), dict))


@dataclass(frozen=True)
class Sweep:
    """A checked sweep config: the configurations (validated, seed 0) in grid order."""

    backend: str
    base: dict[str, Any]  # the file's base with the TrainConfig defaults filled in (no seed)
    grid: dict[str, list[Any]]
    seeds: tuple[int, ...]
    overrides: tuple[dict[str, Any], ...]  # per configuration, its grid values
    configs: tuple[TrainConfig, ...]

    def trials(self) -> list[tuple[int, int]]:
        """(configuration index, seed) of every trial, configuration-major."""
        return [(c, s) for c in range(len(self.configs)) for s in self.seeds]


def _label(overrides: dict[str, Any]) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in overrides.items()) or "base"


def _with_path(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with the dotted ``key`` set to ``value`` (missing dicts created)."""
    out = copy.deepcopy(data)
    *parents, last = key.split(".")
    node = out
    for i, part in enumerate(parents):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"grid key {key}: {'.'.join(parents[:i + 1])} is {json.dumps(child)}, "
                              "not an object")
        node = child
    node[last] = copy.deepcopy(value)
    return out


def _check_grid(grid: Any, where: str) -> dict[str, list[Any]]:
    if not isinstance(grid, dict):
        raise UsageError(f"{where}: \"grid\" must be an object of key: [values], got {type(grid).__name__}")
    for key, values in grid.items():
        head, dot, rest = key.partition(".")
        if head not in _FIELDS:
            raise UsageError(f"{where}: unknown grid key {key!r}; known: TrainConfig fields "
                             f"({', '.join(_FIELDS)}) or a dotted path into {' or '.join(_DICT_FIELDS)}")
        if head == "seed":
            raise UsageError(f"{where}: grid key seed: the seeds are \"seeds\", not a grid key")
        if dot and (head not in _DICT_FIELDS or not all(rest.split("."))):
            raise UsageError(f"{where}: grid key {key!r}: a dotted key must be a path into "
                             f"{' or '.join(_DICT_FIELDS)} (e.g. algo_kwargs.learning_rate)")
        if not isinstance(values, list) or not values:
            raise UsageError(f"{where}: grid key {key}: needs a non-empty list of values, "
                             f"got {json.dumps(values)}")
        texts = [json.dumps(v, sort_keys=True) for v in values]
        if len(set(texts)) < len(texts):
            raise UsageError(f"{where}: grid key {key}: duplicate values in {json.dumps(values)}")
    for a, b in itertools.permutations(grid, 2):
        if b.startswith(a + "."):
            raise UsageError(f"{where}: grid keys {a} and {b} overlap (one sets the other); keep one")
    return grid


def _check_seeds(seeds: Any, where: str) -> tuple[int, ...]:
    ok = isinstance(seeds, list) and seeds and all(
        isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**32 for s in seeds)
    if not ok:
        raise UsageError(f"{where}: \"seeds\" must be a non-empty list of integers in [0, 2**32), "
                         f"got {json.dumps(seeds)}")
    if len(set(seeds)) < len(seeds):
        raise UsageError(f"{where}: \"seeds\" has duplicates: {json.dumps(seeds)}")
    return tuple(seeds)


def load_sweep(path: Path) -> Sweep:
    """The sweep config in the JSON file ``path``, every configuration validated; UsageError
    naming the file and the problem (the configuration too, for a TrainConfig error)."""
    data = read_json_object(path, "CONFIG")
    where = f"CONFIG {path}"
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise UsageError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(_TOP_KEYS)}")
    backend = data.get("backend", "sb3")
    if backend not in BACKENDS:
        raise UsageError(f"{where}: \"backend\" must be one of {', '.join(BACKENDS)}, "
                         f"got {json.dumps(backend)}")
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise UsageError(f"{where}: \"base\" must be an object of TrainConfig fields, "
                         f"got {type(base).__name__}")
    unknown = [k for k in base if k not in _FIELDS]
    if unknown:
        raise UsageError(f"{where}: base: unknown key(s) {', '.join(unknown)}; known: {', '.join(_FIELDS)}")
    if "seed" in base:
        raise UsageError(f"{where}: base: seed: the seeds are \"seeds\", not a base field")
    grid = _check_grid(data.get("grid", {}), where)
    seeds = _check_seeds(data.get("seeds", list(DEFAULT_SEEDS)), where)
    overrides, configs = [], []
    for index, values in enumerate(itertools.product(*grid.values())):
        chosen = dict(zip(grid, values, strict=True))
        label = f"configuration {index} ({_label(chosen)})"
        fields = copy.deepcopy(base)
        try:
            for key, value in chosen.items():
                fields = _with_path(fields, key, value)
            cfg = TrainConfig(**fields).validated()
            if backend == "rllib":
                from agents.rllib_train import rllib_settings

                rllib_settings(cfg)  # algorithm and arguments RLlib can take
        except ConfigError as exc:
            raise UsageError(f"{where}: {label}: {exc}") from exc
        overrides.append(chosen)
        configs.append(cfg)
    resolved = dataclasses.asdict(TrainConfig(**base))
    del resolved["seed"]
    return Sweep(backend, resolved, grid, seeds, tuple(overrides), tuple(configs))


def _run_metrics(backend: str, policy: Path) -> dict[str, float | None]:
    """IAE, IAE_P, IAE_S, mean_reward of the validation of the model at ``policy`` (its
    sidecar's evaluation at the model's timesteps for sb3; the last one for rllib)."""
    record = json.loads(policy.with_suffix(".json").read_text(encoding="utf-8"))
    evaluations = record["evaluations"]
    if backend == "sb3":
        steps = record["model"]["timesteps"]
        evaluations = [e for e in evaluations if e["timesteps"] == steps]
        if not evaluations:
            raise RuntimeError(f"{policy.name}: no validation at its {steps} timesteps in its sidecar")
    e = evaluations[-1]
    iae = None if e["IAE_P"] is None or e["IAE_S"] is None else finite_or_none(e["IAE_P"] + e["IAE_S"])
    return {"IAE": iae, "IAE_P": e["IAE_P"], "IAE_S": e["IAE_S"], "mean_reward": e["mean_reward"]}


def _trial(config: dict[str, Any], trials: list[tuple[int, int, dict[str, Any]]], backend: str) -> None:
    """A Tune function trainable: train trial ``config["trial"]`` into a temporary directory,
    report its metrics with the directory as its checkpoint (Tune copies it to storage)."""
    from ray import tune

    index, seed, fields = trials[config["trial"]]
    cfg = TrainConfig(**fields)
    tmp = Path(tempfile.mkdtemp(prefix="formation_sweep_"))
    try:
        # the run's sidecars name the command that reruns this trial alone, with the
        # TRIAL_CONFIG written beside them below (the sweep copies it out with the best run)
        command = ["--config", TRIAL_CONFIG, *(["--backend", "rllib", "--num-env-runners", "0"]
                                               if backend == "rllib" else [])]
        if backend == "rllib":
            from agents.rllib_train import train_rllib

            policy = train_rllib(cfg, tmp, command, num_env_runners=0)
        else:
            from agents.train import train

            policy = train(cfg, tmp, command)
        atomic_write_json(tmp / TRIAL_CONFIG, fields)
        metrics = {"config_index": index, "seed": seed, **_run_metrics(backend, policy)}
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(tmp)))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _root_error(error: BaseException) -> BaseException:
    """The exception a trial raised, out of Ray's wrappers (RayTaskError, TuneError); its own
    causes stay (a ConfigError stays one, not the SB3 error it names)."""
    from ray.exceptions import RayError
    from ray.tune import TuneError

    while isinstance(error, (RayError, TuneError)):
        cause = getattr(error, "cause", None) or error.__cause__
        if not isinstance(cause, BaseException) or cause is error:
            break
        error = cause
    return error


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: Tune's loggers that print a failed trial's traceback (this command reports it in one line)
_TRIAL_ERROR_LOGGERS = ("ray.tune.execution.tune_controller", "ray.tune.tune",
                        "ray.tune.analysis.experiment_analysis")  # (the last: unstarted trials on Ctrl-C)


@contextlib.contextmanager
def _quiet_tune() -> Iterator[None]:
    """Tune without console output but its warnings: its new output engine (Ray 2.61) prints
    the experiment's header and paths even at verbose=0 (the legacy one is silent there),
    and a failed trial's traceback is logged as an error, besides the trial's error.txt."""
    previous = os.environ.get("RAY_AIR_NEW_OUTPUT")
    levels = {name: logging.getLogger(name).level for name in ("ray.tune", *_TRIAL_ERROR_LOGGERS)}
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    logging.getLogger("ray.tune").setLevel(max(levels["ray.tune"], logging.WARNING))
    for name in _TRIAL_ERROR_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
        if previous is None:
            del os.environ["RAY_AIR_NEW_OUTPUT"]
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = previous


def run_sweep(sweep: Sweep, storage: str, max_concurrent: int | None = None) -> list[dict[str, Any]]:
    """Run every trial of ``sweep`` on the Ray already initialised; per trial (in
    :meth:`Sweep.trials` order) its metrics and ``checkpoint`` (a ray.tune.Checkpoint).
    RuntimeError naming the first failed trial and its error; KeyboardInterrupt if a
    trial did not finish (Ctrl-C)."""
    from ray import tune

    table = [(c, s, dataclasses.asdict(dataclasses.replace(sweep.configs[c], seed=s)))
             for c, s in sweep.trials()]
    trainable = tune.with_resources(tune.with_parameters(_trial, trials=table, backend=sweep.backend),
                                    {"cpu": 1})
    tuner = tune.Tuner(trainable, param_space={"trial": tune.grid_search(list(range(len(table))))},
                       tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent),
                       run_config=tune.RunConfig(name="sweep", storage_path=storage, verbose=0))
    with _quiet_tune():
        grid = tuner.fit()
    by_trial: dict[int, Any] = {}
    for result in grid:
        if "trial" in (result.config or {}):  # no config: a trial that never started (Ctrl-C)
            by_trial[result.config["trial"]] = result
    failed = [(i, r) for i, r in sorted(by_trial.items()) if r.error is not None]
    if any(isinstance(_root_error(r.error), KeyboardInterrupt) for _, r in failed):
        raise KeyboardInterrupt("a trial was interrupted")  # Ctrl-C reached the trials too
    if failed:
        i, result = failed[0]
        c, s, _ = table[i]
        error = _root_error(result.error)
        more = f" ({len(failed) - 1} more trial(s) failed)" if len(failed) > 1 else ""
        raise RuntimeError(f"trial {i}, configuration {c} ({_label(sweep.overrides[c])}) seed {s}, failed: "
                           f"{type(error).__name__}: {_one_line(error)}{more} "
                           f"(traceback: {result.path}/error.txt)")
    out = []
    for i, (c, s, _) in enumerate(table):
        result = by_trial.get(i)
        if result is None or result.checkpoint is None or "IAE" not in (result.metrics or {}):
            raise KeyboardInterrupt(f"trial {i} (configuration {c}, seed {s}) did not finish")
        out.append({"config_index": c, "seed": s, **{k: result.metrics[k] for k in METRICS},
                    "checkpoint": result.checkpoint})
    return out


def _stats(values: list[float | None]) -> dict[str, float | None]:
    """{"mean", "ci95"} over ``values`` (None if any is None: a non-finite validation)."""
    if any(v is None for v in values):
        return {"mean": None, "ci95": None}
    mean, half = mean_ci95(values)
    return {"mean": finite_or_none(mean), "ci95": finite_or_none(half)}


def summarize(sweep: Sweep, runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The "configurations" of sweep.json: per configuration (grid order) the statistics
    over its seeds and every seed's values (sorted by seed)."""
    out = []
    for index, overrides in enumerate(sweep.overrides):
        per_seed = sorted(({"seed": r["seed"], **{k: r[k] for k in METRICS}} for r in runs
                           if r["config_index"] == index), key=lambda r: r["seed"])
        out.append({"index": index, "overrides": overrides, "n": len(per_seed),
                    **{k: _stats([r[k] for r in per_seed]) for k in METRICS}, "per_seed": per_seed})
    return out


def best_run(configurations: list[dict[str, Any]]) -> tuple[int, int, float]:
    """(configuration index, seed, IAE): the configuration of lowest mean IAE, in it the seed
    of lowest IAE (ties: the first). RuntimeError if no configuration has a finite one."""
    finite = [c for c in configurations if c["IAE"]["mean"] is not None]
    if not finite:
        raise RuntimeError("no configuration has a finite validation IAE; no best run")
    config = min(finite, key=lambda c: c["IAE"]["mean"])
    run = min(config["per_seed"], key=lambda r: r["IAE"])
    return config["index"], run["seed"], run["IAE"]


def _cell(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value)
    return text.replace("|", "\\|")


def _num(stats: dict[str, float | None], ci: bool = False) -> str:
    if stats["mean"] is None:
        return "n/a"
    return f"{stats['mean']:.4g} ± {stats['ci95']:.2g}" if ci else f"{stats['mean']:.4g}"


def markdown_table(sweep: Sweep, configurations: list[dict[str, Any]], best: int | None = None) -> str:
    """One row per configuration: its grid values, n, IAE mean ± 95 % CI half-width over
    seeds, IAE_P, IAE_S and mean return (means); the best configuration marked *."""
    head = ["#", *sweep.grid, "n", "IAE (± ci95)", "IAE_P", "IAE_S", "mean return"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for c in configurations:
        mark = "*" if c["index"] == best else ""
        row = [f"{c['index']}{mark}", *(_cell(v) for v in c["overrides"].values()), str(c["n"]),
               _num(c["IAE"], ci=True), _num(c["IAE_P"]), _num(c["IAE_S"]), _num(c["mean_reward"])]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _copy_best(checkpoint: Any, backend: str, out: Path) -> Path:
    """Copy the policy and its sidecar out of the Tune ``checkpoint`` into ``out`` (the
    sidecar first, each file whole); returns the policy's path."""
    policy, side = POLICY_FILES[backend]
    with checkpoint.as_directory() as src:
        for name in (TRIAL_CONFIG, side, policy):
            with atomic_path(out / name) as tmp:
                shutil.copyfile(Path(src) / name, tmp)
    return out / policy


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = command_parser("formation-env sweep", __doc__.split("\n")[0])
    p.add_argument("config", type=Path, metavar="CONFIG",
                   help="the sweep's JSON file (see the module docstring)")
    p.add_argument("--out", type=Path, default=argparse.SUPPRESS, help="output directory, new or empty "
                   "(default: runs/sweep_<CONFIG stem>)")
    p.add_argument("--overwrite", action="store_true", help="delete the contents of a non-empty --out first")
    p.add_argument("--address", default=argparse.SUPPRESS, help="the Ray cluster to join (`auto`: the one "
                   "started here by `ray start`; default: a local Ray for this sweep)")
    p.add_argument("--storage", default=argparse.SUPPRESS, help="where Tune keeps the trials' runs: on a "
                   "cluster a path every node shares or s3://... (default: DIR/tune)")
    p.add_argument("--max-concurrent", type=at_least(1), default=argparse.SUPPRESS, metavar="K",
                   help="at most K trials at a time (default: as many as the CPUs allow)")
    args = p.parse_args(argv)
    for name in ("out", "address", "storage", "max_concurrent"):  # SUPPRESS: no "(default: None)" in --help
        setattr(args, name, getattr(args, name, None))
    sweep = load_sweep(args.config)
    out = args.out or Path("runs") / f"sweep_{args.config.stem}"
    check_run_dir(out, args.overwrite)
    storage = args.storage
    if storage is None or "://" not in storage:
        local = Path(storage) if storage else out / "tune"
        check_output_dir(local, "--storage")
        storage = str(local.resolve())
    try:
        import ray
        from ray import tune  # noqa: F401
    except ImportError as exc:
        raise UsageError("sweep needs Ray Tune: pip install 'formation-env[ray]'") from exc
    if sweep.backend == "rllib":
        from agents.rllib_train import require_ray

        require_ray()
    empty_run_dir(out, args.overwrite)
    started = not ray.is_initialized()
    if started:
        # "local": a new Ray of this machine's CPUs; with no address ray.init() would join a cluster
        # `ray start` left running here (or RAY_ADDRESS), which --address asks for explicitly
        kwargs: dict[str, Any] = ({"address": args.address} if args.address
                                  else {"address": "local", "include_dashboard": False})
        ray.init(log_to_driver=False, logging_level=logging.WARNING, **kwargs)
    try:
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        if nodes > 1 and args.storage is None:
            print(f"formation-env sweep: warning: {nodes} Ray nodes but no --storage: {storage} must be "
                  "shared by every node (NFS), else the trials' runs stay on the nodes that ran them",
                  file=sys.stderr)
        runs = run_sweep(sweep, storage, args.max_concurrent)
        configurations = summarize(sweep, runs)
        index, seed, iae = best_run(configurations)
        checkpoint = next(r["checkpoint"] for r in runs if r["config_index"] == index and r["seed"] == seed)
        policy = _copy_best(checkpoint, sweep.backend, out)
    finally:
        if started:
            ray.shutdown()
    table = markdown_table(sweep, configurations, best=index)
    atomic_write_json(out / "sweep.json", {
        "format": FORMAT, "command": "formation-env sweep " + shlex.join(argv), "backend": sweep.backend,
        "base": sweep.base, "grid": sweep.grid, "seeds": list(sweep.seeds), "configurations": configurations,
        "best": {"configuration": index, "seed": seed, "IAE": iae, "policy": str(policy)}})
    best_line = (f"best: configuration {index} ({_label(sweep.overrides[index])}), seed {seed}, "
                 f"IAE {iae:.4g}: {policy} (sidecar {policy.with_suffix('.json').name})")
    atomic_write_text(out / "sweep.md", f"# formation-env sweep {shlex.join(argv)}\n\n{table}\n{best_line}\n")
    print(table + "\n" + best_line)
    print(f"written: {out / 'sweep.json'}, {out / 'sweep.md'}; Tune runs: {storage}")
    return 0
