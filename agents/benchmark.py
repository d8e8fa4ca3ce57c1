"""The headline comparison: learned vs analytical compensation on held-out scenarios.

    formation-env benchmark [--seeds 20] [--out out/benchmark] [--json FILE] [--quick]
    formation-env evaluate POLICY [--scenario NAME ...] [--seeds 20] [--json FILE]

Methods: ``none``, ``fixed`` and ``adaptive`` compensation (the paper's three, 40 %-wrong
initial estimates), ``learned_replace`` (a policy replacing the compensation layer) and
``learned_residual`` (a residual on top of adaptive compensation); the learned ones are the
policies shipped in ``agents/policies`` (made by ``formation-env train``, commands in their
sidecars). Scenarios: the paper's; theta +-40 %; a payload mid-run; sensor noise; a
trajectory family unseen in training. Seeds 10**6 + k (training and validation never use
them). Metrics per run: IAE/ITAE of P_F and S_F, RMSE, failure (collision/divergence),
control effort; summarised as mean and 95 % t-interval over seeds, the mean of the worst
10 % of runs, and the paired difference to adaptive compensation (same seeds) with its
95 % interval.
"""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

import numpy as np

from agents.evaluation import BASELINES, METRICS, TEST_SEED0, load_method, rollout
from agents.plots import benchmark_figures
from agents.stats import mean_ci95, worst_fraction_mean
from formation_env.cli import at_least, check_output_dir, check_output_file, command_parser
from formation_env.files import atomic_write_text, strict_json
from formation_env.scenarios import SCENARIOS as ALL_SCENARIOS
from formation_env.scenarios import get_scenario
from formation_env.validation import config_int

__all__ = ["POLICY_DIR", "SCENARIOS", "main", "main_evaluate", "run_benchmark", "summarise"]

POLICY_DIR = Path(__file__).resolve().parent / "policies"
LEARNED = {"learned_replace": POLICY_DIR / "ppo_compensation.zip",
           "learned_residual": POLICY_DIR / "ppo_residual.zip"}
SCENARIOS = ("paper", "test_theta", "test_payload", "test_noise", "test_trajectories")
TABLE_METRICS = ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S")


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


def run_benchmark(methods: dict[str, str], scenarios=SCENARIOS, num_seeds: int = 20,
                  seed0: int = TEST_SEED0, reference: str = "adaptive") -> tuple[list[dict], dict]:
    """Rows for every (method, scenario) and the paper-scenario paths of formation 0.

    With ``reference`` among the methods, each row also gets ``vs_<reference>``: the
    per-seed paired difference (method - reference) of IAE_P and IAE_S, mean and 95 %
    interval (every method runs the same seeds, so the pairing removes the seed-to-seed
    spread that dominates the unpaired intervals). Every method, scenario and count is
    checked before the first rollout."""
    config_int(num_seeds, "num_seeds", low=1)
    config_int(seed0, "seed0", low=0)
    for sc in scenarios:
        get_scenario(sc)
    loaded = {name: load_method(spec, name) for name, spec in methods.items()}
    rows, paths, per_seed = [], {}, {}
    for name, method in loaded.items():
        for sc in scenarios:
            runs = rollout(method, sc, num_seeds, seed0, record=(sc == "paper"))
            rows.append(summarise(name, sc, runs))
            per_seed[(name, sc)] = runs
            if sc == "paper":
                paths[name] = runs["run"]
    if reference in methods:
        for row in rows:
            ref = per_seed[(reference, row["scenario"])]
            own = per_seed[(row["method"], row["scenario"])]
            row[f"vs_{reference}"] = {
                m: dict(zip(("mean", "ci95"), mean_ci95(own[m] - ref[m]), strict=True))
                for m in ("IAE_P", "IAE_S")}
    return rows, paths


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


def _report(rows: list[dict], paths: dict, out: Path, json_path: Path | None, figures: bool) -> None:
    """Print the table; write benchmark.md/.csv (and figures) in ``out``, the JSON to
    ``json_path``: each file atomically, all serialised before the first is written."""
    table = markdown(rows)
    texts = {out / "benchmark.md": table + "\n", out / "benchmark.csv": csv_text(rows)}
    if json_path:
        texts[json_path] = strict_json({"results": rows})
    print(table)
    for path, text in texts.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    if figures:
        print("figures:", ", ".join(str(p) for p in benchmark_figures(rows, paths, out)))
    if json_path:
        print("json:", json_path)


def _add_outputs(p, out: str) -> None:
    p.add_argument("--out", type=Path, default=Path(out), help="directory of benchmark.md/.csv (and figures)")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON here")


def _check_outputs(args) -> None:
    """UsageError unless the outputs can be written (before any computation)."""
    check_output_dir(args.out, "--out")
    if args.json:
        check_output_file(args.json, "--json")


def main(argv: list[str] | None = None) -> int:
    p = command_parser("formation-env benchmark", __doc__.split("\n")[0])
    p.add_argument("--seeds", type=at_least(1), default=20, help="test seeds per scenario")
    _add_outputs(p, "out/benchmark")
    p.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    p.add_argument("--quick", action="store_true", help="3 seeds, 2 scenarios (smoke test)")
    args = p.parse_args(argv)
    _check_outputs(args)
    methods = {b: b for b in BASELINES}
    for name, path in LEARNED.items():
        methods[name] = str(path)
    scenarios = SCENARIOS[:2] if args.quick else SCENARIOS
    rows, paths = run_benchmark(methods, scenarios, 3 if args.quick else args.seeds)
    _report(rows, paths, args.out, args.json, not args.no_figures)
    return 0


def main_evaluate(argv: list[str] | None = None) -> int:
    p = command_parser("formation-env evaluate", "roll a saved policy or a baseline over scenarios and seeds")
    p.add_argument("policy", help="none | fixed | adaptive | path/to/model.zip (with its .json sidecar)")
    p.add_argument("--scenario", action="append", choices=list(ALL_SCENARIOS), default=argparse.SUPPRESS,
                   help=f"repeatable (default: {', '.join(SCENARIOS)})")
    p.add_argument("--seeds", type=at_least(1), default=20, help="formations (seeds) per scenario")
    p.add_argument("--seed0", type=at_least(0), default=TEST_SEED0, help="seed of formation 0")
    _add_outputs(p, "out/evaluate")
    args = p.parse_args(argv)
    _check_outputs(args)
    scenarios = tuple(getattr(args, "scenario", SCENARIOS))
    rows, paths = run_benchmark({Path(args.policy).stem: args.policy}, scenarios, args.seeds, args.seed0)
    _report(rows, paths, args.out, args.json, figures=False)
    return 0
