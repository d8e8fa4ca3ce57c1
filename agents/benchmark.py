"""The headline comparison: learned vs analytical compensation on held-out scenarios.

    formation-env benchmark [--policy NAME=PATH ...] [--algo A --layer L ...] [--no-shipped]
                            [--scenario NAME ...] [--seeds 20] [--out out/benchmark] [--json FILE]
                            [--quick] [--no-figures]
    formation-env benchmark --suite obstacles [--policy NAME=PATH ...] [--scenario NAME ...] [--seeds 20]
                            [--out DIR] [--json FILE] [--no-shipped]   (agents/obstacle_suite.py)
    formation-env evaluate POLICY [--algo A --layer L ...] [--scenario NAME ...] [--seeds 20]
                           [--seed0 S] [--json FILE] [--plot] [--out out/evaluate]

Methods: ``none``, ``fixed`` and ``adaptive`` compensation (the paper's three, 40 %-wrong
initial estimates), ``learned_replace`` (a policy replacing the compensation layer) and
``learned_residual`` (a residual on top of adaptive compensation); the learned ones are the
policies shipped in ``agents/policies`` (made by ``formation-env train``, commands in their
sidecars; ``--no-shipped`` leaves them out). ``--policy NAME=PATH`` (repeatable) adds any
SB3 zip under NAME: its sidecar (PATH with .json) says its algorithm, layer and env
settings; for zips without one, ``--algo``/``--layer``/``--residual-base``/
``--residual-scale`` say them, for all of them at once (so two sidecar-less zips of
different kinds need a sidecar for one of them; a zip with a sidecar must agree with the
flags). Scenarios: the paper's; theta +-40 %; a payload mid-run; sensor noise; a
trajectory family unseen in training (``--scenario`` runs a part). Seeds 10**6 + k
(training and validation never use them). Metrics per run: IAE/ITAE of P_F and S_F, RMSE,
failure (collision/divergence), control effort; summarised as mean and 95 % t-interval
over seeds, the mean of the worst 10 % of runs, and the paired difference to adaptive
compensation (same seeds) with its 95 % interval.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import re
import sys
from collections.abc import Callable, Collection, Mapping
from pathlib import Path

import numpy as np

from agents.evaluation import (
    BASELINES,
    METRICS,
    TEST_SEED0,
    Method,
    PolicySpec,
    flag,
    is_exported,
    load_method,
    paired_differences,
    rollout,
)
from agents.models import SB3_ALGOS, check_choice
from agents.plots import adaptation_figure, benchmark_figures, episode_figures
from agents.stats import mean_ci95, worst_fraction_mean
from formation_env.cli import (
    MAX_COUNT,
    UsageError,
    at_least,
    check_output_dir,
    check_output_file,
    command_parser,
    positive_number,
)
from formation_env.envs.scenarios import SCENARIOS as ALL_SCENARIOS
from formation_env.envs.scenarios import get_scenario
from formation_env.errors import FormationEnvError
from formation_env.files import atomic_write_text, strict_json
from formation_env.obstacles.scenes import SUITE as OBSTACLE_SUITE
from formation_env.online import ONLINE_PLANNERS
from formation_env.sim.constants import DEFAULT_NOISE_METHOD, NOISE_METHODS
from formation_env.validation import config_int

__all__ = ["POLICY_DIR", "SCENARIOS", "main", "main_evaluate", "parse_policies", "run_benchmark", "summarise"]

POLICY_DIR = Path(__file__).resolve().parent / "policies"
LEARNED = {"learned_replace": POLICY_DIR / "ppo_compensation.zip",
           "learned_residual": POLICY_DIR / "ppo_residual.zip",
           "learned_replace_history": POLICY_DIR / "ppo_compensation_history.zip",
           "learned_residual_history": POLICY_DIR / "ppo_residual_history.zip"}
#: the shipped agents of the obstacle suite (benchmark --suite obstacles)
LEARNED_PLANNING = {"learned_planning": POLICY_DIR / "ppo_planning.zip"}
SCENARIOS = ("paper", "test_theta", "test_payload", "test_noise", "test_trajectories", "test_robots")
SUITES = ("compensation", "obstacles")
#: the scenarios whose first episode (formation 0, the first test seed) is recorded
RECORDED = ("paper", "test_robots")
TABLE_METRICS = ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S")
#: A --policy NAME: it names table rows, JSON methods and figure files.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def summarise(method: str, scenario: str, runs: dict) -> dict:
    """One JSON result row from per-seed arrays."""
    row: dict = {"method": method, "scenario": scenario}
    for m in METRICS:
        mean, ci = mean_ci95(runs[m])
        row[m] = {"mean": mean, "ci95": ci}
    row["failure_rate"] = float(np.mean(runs["failure"]))
    row["worst10"] = {m: worst_fraction_mean(runs[m]) for m in ("IAE_P", "IAE_S")}
    row["num_seeds"] = int(len(runs["failure"]))
    return row


def run_benchmark(methods: Mapping[str, str | Method], scenarios=SCENARIOS, num_seeds: int = 20,
                  seed0: int = TEST_SEED0, reference: str = "adaptive",
                  record: Collection[str] = RECORDED,
                  noise_method: str | None = None) -> tuple[list[dict], dict]:
    """Rows for every (method, scenario) and the episodes of formation 0 on the scenarios
    in ``record`` (``{(method, scenario): baselines.reproduce.Run}``).

    ``methods`` maps names to loaded methods or to :func:`load_method` specs. With
    ``reference`` among them, each row also gets ``vs_<reference>``: the per-seed paired
    difference (method - reference) of IAE_P and IAE_S, mean and 95 % interval
    (:func:`agents.evaluation.paired_differences`). Every method, scenario and count is
    checked before the first rollout. ``noise_method``: the sensor noise's generator for
    every rollout (None: the env's default)."""
    config_int(num_seeds, "num_seeds", low=1)
    config_int(seed0, "seed0", low=0)
    for sc in scenarios:
        get_scenario(sc)
    if noise_method is not None:
        check_choice("noise_method", noise_method, NOISE_METHODS)
    loaded = {name: m if isinstance(m, Method) else load_method(m, name) for name, m in methods.items()}
    robots = {name: m.env_kwargs.get("num_robots", 3) for name, m in loaded.items()}
    if len(set(robots.values())) > 1:  # the rows would compare different formations
        raise UsageError("the methods act on formations of different robot counts ("
                         + ", ".join(f"{k}: {v}" for k, v in robots.items()) + "); the baselines run 3 "
                         "robots: benchmark a policy of num_robots > 3 with `formation-env evaluate`")
    from formation_env.envs.core import check_robot_count

    for sc in scenarios:  # every scenario runs those robots (before the first rollout)
        check_robot_count(get_scenario(sc), next(iter(robots.values()), 3))
    rows, episodes, per_seed = [], {}, {}
    for name, method in loaded.items():
        for sc in scenarios:
            runs = rollout(method, sc, num_seeds, seed0, record=sc in record, noise_method=noise_method)
            rows.append(summarise(name, sc, runs))
            per_seed[(name, sc)] = runs
            if sc in record:
                episodes[(name, sc)] = runs["run"]
    if reference in loaded:
        for row in rows:
            row[f"vs_{reference}"] = paired_differences(per_seed[(row["method"], row["scenario"])],
                                                        per_seed[(reference, row["scenario"])])
    return rows, episodes


def markdown(rows: list[dict]) -> str:
    paired = "vs_adaptive" in rows[0]
    head = ("| scenario | method | " + " | ".join(TABLE_METRICS)
            + " | RMSE_P | worst10 IAE_P | failure | effort |"
            + (" IAE_P - adaptive | IAE_S - adaptive |" if paired else ""))
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    order = {s: i for i, s in enumerate(SCENARIOS)}
    for r in sorted(rows, key=lambda r: order.get(r["scenario"], len(order))):
        cells = [f"{r[m]['mean']:.3g} ± {r[m]['ci95']:.2g}" for m in TABLE_METRICS]
        lines.append(f"| {r['scenario']} | {r['method']} | " + " | ".join(cells)
                     + f" | {r['RMSE_P']['mean']:.3g} | {r['worst10']['IAE_P']:.3g} | "
                     f"{r['failure_rate']:.0%} | {r['effort']['mean']:.3g} |"
                     + ("".join(f" {r['vs_adaptive'][m]['mean']:+.3f} ± {r['vs_adaptive'][m]['ci95']:.3f} |"
                                for m in ("IAE_P", "IAE_S")) if paired else ""))
    return "\n".join(lines)


def csv_text(rows: list[dict]) -> str:
    """The rows as CSV (one line per method and scenario)."""
    f = io.StringIO(newline="")
    w = csv.writer(f)
    w.writerow(["method", "scenario", *[f"{m}_{s}" for m in METRICS for s in ("mean", "ci95")],
                "worst10_IAE_P", "worst10_IAE_S", "failure_rate", "num_seeds"])
    for r in rows:
        w.writerow([r["method"], r["scenario"], *[r[m][s] for m in METRICS for s in ("mean", "ci95")],
                    r["worst10"]["IAE_P"], r["worst10"]["IAE_S"], r["failure_rate"], r["num_seeds"]])
    return f.getvalue()


def _report(rows: list[dict], methods: Mapping[str, Method], out: Path, json_path: Path | None,
            figures: Callable[[], list[Path]] | None = None,
            noise_method: str = DEFAULT_NOISE_METHOD) -> None:
    """Print the table; write benchmark.md/.csv in ``out`` and the JSON (results, what each
    method is, and the rollouts' noise_method) to ``json_path``, each file atomically, all
    serialised before the first is written; then call ``figures`` (it writes them) and list
    its files."""
    table = markdown(rows)
    texts = {out / "benchmark.md": table + "\n", out / "benchmark.csv": csv_text(rows)}
    if json_path:
        sources = {name: m.source for name, m in methods.items()}
        texts[json_path] = strict_json({"results": rows, "methods": sources, "noise_method": noise_method})
    print(table)
    for path, text in texts.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    if figures:
        print("figures:", ", ".join(str(p) for p in figures()))
    if json_path:
        print("json:", json_path)


def _add_outputs(p: argparse.ArgumentParser, out: str) -> None:
    p.add_argument("--out", type=Path, default=Path(out), help="directory of benchmark.md/.csv (and figures)")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON here")


def _add_policy_flags(p: argparse.ArgumentParser, which: str) -> None:
    """--algo, --layer, --residual-base, --residual-scale: how to run ``which`` without a
    sidecar (a sidecar's values win; the flags may not contradict them)."""
    from formation_env.compensation import COMPENSATORS
    from formation_env.envs.action_layers import ACTION_LAYERS

    g = p.add_argument_group(f"how to run {which} without a sidecar (the zip's path with .json, "
                             "docs/sidecar.md); with one, they may only agree with it")
    g.add_argument("--algo", choices=SB3_ALGOS, default=argparse.SUPPRESS,
                   help="its SB3 algorithm (default: read from the zip's saved data, if it tells)")
    g.add_argument("--layer", choices=ACTION_LAYERS, default=argparse.SUPPRESS,
                   help="the action layer it acts in (default: none; required)")
    g.add_argument("--residual-base", choices=COMPENSATORS, default=argparse.SUPPRESS,
                   help="--layer residual: the compensator under it (default: adaptive)")
    g.add_argument("--residual-scale", type=positive_number, nargs=2, metavar=("U", "W"),
                   default=argparse.SUPPRESS,
                   help="--layer residual: its residual [m/s, rad/s] at |a| = 1 (default: 0.2 0.5)")
    g.add_argument("--obs-history", type=at_least(0), metavar="H", default=argparse.SUPPRESS,
                   help="the past steps in its observations (train --obs-history; default: 0)")
    g.add_argument("--num-robots", type=at_least(3), metavar="R", default=argparse.SUPPRESS,
                   help="the robots per formation it was trained with (train --num-robots; default: 3)")


def _policy_spec(args: argparse.Namespace) -> PolicySpec:
    scale = getattr(args, "residual_scale", None)
    return PolicySpec(getattr(args, "algo", None), getattr(args, "layer", None),
                      getattr(args, "residual_base", None), tuple(scale) if scale else None,
                      getattr(args, "obs_history", None), getattr(args, "num_robots", None))


def _check_outputs(args: argparse.Namespace, policies: Collection[Path] = ()) -> None:
    """UsageError unless the outputs can be written (before any computation), and --json is
    neither one of the ``policies`` nor a sidecar of one (model.json beside model.zip)."""
    check_output_dir(args.out, "--out")
    if args.json:
        check_output_file(args.json, "--json")
        for policy in policies:
            if args.json.resolve() in (policy.resolve(), policy.with_suffix(".json").resolve()):
                raise UsageError(f"--json {args.json}: that is {policy} or its sidecar; write the results "
                                 "elsewhere")


def parse_policies(entries: list[str]) -> dict[str, Path]:
    """``--policy NAME=PATH`` entries as {NAME: PATH}; UsageError for a malformed entry, a
    NAME used twice or taken by a built-in method, or a PATH that is no file."""
    builtin = (*BASELINES, *LEARNED)
    policies: dict[str, Path] = {}
    for entry in entries:
        name, sep, path = entry.partition("=")
        if not sep or not path:
            raise UsageError(f"--policy {entry!r}: give NAME=PATH, e.g. mine=model.zip")
        if not _NAME.fullmatch(name):
            raise UsageError(f"--policy {entry!r}: NAME must be letters, digits and _ . + - (not first), "
                             "since it names table rows, JSON methods and figures")
        if name in builtin:
            raise UsageError(f"--policy {entry!r}: {name} is a built-in method ({', '.join(builtin)}); "
                             "choose another name")
        if name in policies:
            raise UsageError(f"--policy {name} given twice; each NAME once")
        if not (Path(path).is_file() or is_exported(Path(path))):
            raise UsageError(f"--policy {entry!r}: no such file {path} (an SB3 model zip, an exported .pt "
                             "or an RLlib checkpoint directory)")
        policies[name] = Path(path)
    return policies


def _add_noise_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--noise-method", choices=NOISE_METHODS, default=DEFAULT_NOISE_METHOD,
                   help="the sensor noise's generator in every rollout (box-muller: the default until "
                   "commit 598ff52, to reproduce earlier runs' numbers)")


def _one_torch_thread() -> None:
    """Run torch's ops on one thread, as ``train`` does (``torch_threads`` 1): the policies
    are small MLPs over ~100 rows per call, and a second intra-op thread only contends with
    the env (``benchmark`` took 5.5 min with torch's default and 33 s with one thread on
    this 2-core machine with another job on it; the same numbers). A user's own
    OMP_NUM_THREADS is kept."""
    if "OMP_NUM_THREADS" not in os.environ:
        import torch

        torch.set_num_threads(1)


def main(argv: list[str] | None = None) -> int:
    p = command_parser("formation-env benchmark", __doc__.split("\n")[0])
    p.add_argument("--policy", action="append", metavar="NAME=PATH", default=argparse.SUPPRESS,
                   help="repeatable: also benchmark the policy PATH (SB3 zip, or train --backend rllib's "
                   ".pt or checkpoint) as method NAME (default: none)")
    p.add_argument("--suite", choices=SUITES, default="compensation",
                   help="compensation: learned vs analytical compensation on the held-out scenarios "
                   "(default); obstacles: the on-line planners (and --policy agents) on the obstacle "
                   "scenarios (agents/obstacle_suite.py)")
    p.add_argument("--no-shipped", action="store_true", help="leave out the shipped learned policies")
    p.add_argument("--scenario", action="append", choices=(*SCENARIOS, *OBSTACLE_SUITE),
                   default=argparse.SUPPRESS,
                   help="repeatable: run only these (default: the suite's all; the first 2 with --quick)")
    p.add_argument("--seeds", type=at_least(1, below=MAX_COUNT + 1), default=argparse.SUPPRESS,
                   help="test seeds per scenario (default: 20; 3 with --quick)")
    _add_outputs(p, "out/benchmark")
    p.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    _add_noise_flag(p)
    p.add_argument("--quick", action="store_true",
                   help="3 seeds, 2 scenarios, unless --seeds / --scenario say (a smoke test)")
    _add_policy_flags(p, "a --policy zip")
    args = p.parse_args(argv)
    _one_torch_thread()
    if args.suite == "obstacles":
        return _main_obstacles(args)
    wrong = [s for s in getattr(args, "scenario", ()) if s not in SCENARIOS]
    if wrong:
        raise UsageError(f"--scenario {wrong[0]}: an obstacle scenario; run it with --suite obstacles "
                         f"(the compensation suite has {', '.join(SCENARIOS)})")
    policies = parse_policies(getattr(args, "policy", []))
    _check_outputs(args, [*policies.values(), *LEARNED.values()])
    given = _policy_spec(args)
    if given.given() and not policies:
        raise UsageError(f"{', '.join(map(flag, given.given()))}: "
                         "describe --policy zips, and no --policy was given")
    methods: dict[str, Method] = {b: load_method(b) for b in BASELINES}
    if not args.no_shipped:
        methods.update({name: load_method(str(path), name) for name, path in LEARNED.items()})
    methods.update({name: load_method(str(path), name, given) for name, path in policies.items()})
    scenarios = tuple(dict.fromkeys(getattr(args, "scenario", SCENARIOS[:2] if args.quick else SCENARIOS)))
    rows, episodes = run_benchmark(methods, scenarios, getattr(args, "seeds", 3 if args.quick else 20),
                                   noise_method=args.noise_method)
    paper = {name: run for (name, sc), run in episodes.items() if sc == "paper"}

    def figures() -> list[Path]:
        files = benchmark_figures(rows, paper, args.out)
        adaptation = _adaptation(rows, episodes, args.out)
        return files + ([adaptation] if adaptation else [])

    _report(rows, methods, args.out, args.json, None if args.no_figures else figures, args.noise_method)
    return 0


def _main_obstacles(args: argparse.Namespace) -> int:
    """``benchmark --suite obstacles``: the three on-line planners and any --policy, on the
    obstacle scenarios; writes benchmark_obstacles.md (and --json)."""
    from agents.obstacle_suite import planner_method, run_obstacle_suite, suite_markdown

    wrong = [s for s in getattr(args, "scenario", ()) if s not in OBSTACLE_SUITE]
    if wrong:
        raise UsageError(f"--scenario {wrong[0]}: not an obstacle scenario; --suite obstacles runs "
                         f"{', '.join(OBSTACLE_SUITE)}")
    if args.no_figures or args.noise_method != DEFAULT_NOISE_METHOD:
        raise UsageError("--no-figures and --noise-method are for --suite compensation (the obstacle suite "
                         "draws no figure and its scenes have no sensor noise)")
    policies = parse_policies(getattr(args, "policy", []))
    taken = sorted(set(policies) & {*LEARNED_PLANNING, *ONLINE_PLANNERS})
    if taken:
        raise UsageError(f"--policy {taken[0]}: a built-in method of the obstacle suite "
                         f"({', '.join([*ONLINE_PLANNERS, *LEARNED_PLANNING])}); choose another name")
    _check_outputs(args, [*policies.values(), *LEARNED_PLANNING.values()])
    given = _policy_spec(args)
    methods = {p: planner_method(p) for p in ONLINE_PLANNERS}
    if not args.no_shipped:
        methods.update({name: load_method(str(path), name) for name, path in LEARNED_PLANNING.items()})
    methods.update({name: load_method(str(path), name, given) for name, path in policies.items()})
    default = OBSTACLE_SUITE[:2] if args.quick else OBSTACLE_SUITE
    scenarios = tuple(dict.fromkeys(getattr(args, "scenario", default)))
    rows = run_obstacle_suite(methods, scenarios, getattr(args, "seeds", 3 if args.quick else 20))
    table = suite_markdown(rows)
    texts = {args.out / "benchmark_obstacles.md": table + "\n"}
    if args.json:
        texts[args.json] = strict_json({"suite": "obstacles", "results": rows,
                                        "methods": {name: m.source for name, m in methods.items()}})
    print(table)
    for path, text in texts.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    if args.json:
        print("json:", args.json)
    return 0


def _adaptation(rows: list[dict], episodes: dict, out: Path) -> Path | None:
    """adaptation_test_robots.png: the first test_robots episode of adaptive compensation
    and of the learned method with the lowest mean IAE_P + IAE_S there (picked for the
    figure only); None without both."""
    scored = [(r["IAE_P"]["mean"] + r["IAE_S"]["mean"], r["method"]) for r in rows
              if r["scenario"] == "test_robots" and r["method"] not in BASELINES]
    runs = {name: run for (name, sc), run in episodes.items() if sc == "test_robots"}
    if not scored or "adaptive" not in runs:
        return None
    best = min(scored)[1]
    from formation_env.envs.scenarios import get_scenario
    from formation_env.sim.rng import formation_keys

    randomization = get_scenario("test_robots").randomization
    keys = formation_keys(TEST_SEED0, np.zeros(1, np.int64))  # formation 0 of the first seed
    index = randomization.robot_set_index(keys, np.zeros(1, np.uint64))
    names = randomization.robot_sets[int(index[0])]
    robots = f"3 x {names[0]}" if len(names) == 1 else ", ".join(names)
    title = (f"test_robots, seed {TEST_SEED0} (robots {robots}; the compensators start from the nominal "
             f"estimates): error norms")
    return adaptation_figure(runs, "adaptive", best, title, out / "adaptation_test_robots.png")


def _runnable(scenarios: tuple[str, ...], robots: int) -> tuple[tuple[str, ...], list[str]]:
    """(the scenarios an env of ``robots`` robots runs, the names of the others)."""
    from formation_env.envs.core import check_robot_count

    keep, skipped = [], []
    for name in scenarios:
        try:
            check_robot_count(get_scenario(name), robots)
            keep.append(name)
        except FormationEnvError:
            skipped.append(name)
    return tuple(keep), skipped


def main_evaluate(argv: list[str] | None = None) -> int:
    p = command_parser("formation-env evaluate", "roll a baseline or any SB3 policy zip over scenarios")
    p.add_argument("policy", help="none | fixed | adaptive | path/to/model.zip (with its .json sidecar, "
                   "or --layer and maybe --algo)")
    p.add_argument("--scenario", action="append", choices=list(ALL_SCENARIOS), default=argparse.SUPPRESS,
                   help=f"repeatable (default: {', '.join(SCENARIOS)})")
    p.add_argument("--seeds", type=at_least(1, below=MAX_COUNT + 1), default=20,
                   help="formations (seeds) per scenario")
    p.add_argument("--seed0", type=at_least(0), default=TEST_SEED0, help="seed of formation 0")
    _add_noise_flag(p)
    p.add_argument("--plot", action="store_true",
                   help="also write Fig. 3 style figures (trajectory, errors) of formation 0's episode on "
                   "each scenario to --out: POLICY_SCENARIO_trajectory.png, POLICY_SCENARIO_errors.png")
    _add_outputs(p, "out/evaluate")
    _add_policy_flags(p, "a POLICY zip")
    args = p.parse_args(argv)
    _one_torch_thread()
    _check_outputs(args, () if args.policy in BASELINES else [Path(args.policy)])
    scenarios = tuple(dict.fromkeys(getattr(args, "scenario", SCENARIOS)))
    name = Path(args.policy).stem
    if args.policy not in BASELINES and name in BASELINES:  # a zip called adaptive.zip is not the baseline
        name = Path(args.policy).name
    methods = {name: load_method(args.policy, name, _policy_spec(args))}
    robots = methods[name].env_kwargs.get("num_robots", 3)
    if robots != 3 and not hasattr(args, "scenario"):  # the defaults that run with R robots
        scenarios, skipped = _runnable(scenarios, robots)
        print(f"formation-env evaluate: num_robots {robots}: default scenarios without "
              f"{', '.join(skipped)} (3-robot only); --scenario picks others", file=sys.stderr)
    rows, episodes = run_benchmark(methods, scenarios, args.seeds, args.seed0,
                                   record=scenarios if args.plot else (), noise_method=args.noise_method)
    _report(rows, methods, args.out, args.json,
            (lambda: episode_figures(episodes, args.out, args.seed0)) if args.plot else None,
            args.noise_method)
    return 0
