"""The obstacle suite: on-line planners (and agents) on the four obstacle scenarios.

    formation-env benchmark --suite obstacles [--scenario NAME ...] [--seeds 20] [--out DIR]
                            [--json FILE] [--policy NAME=PATH ...]

Methods: the analytical on-line planners ``none``, ``scheduled`` and ``reactive``
(:data:`formation_env.online.ONLINE_PLANNERS`), each over the paper's control layer and
adaptive compensation (the residual layer with a zero residual: the same v_ref as the
paper's controller); the shipped ``learned_planning`` (PPO at the ``planning`` layer,
``agents/configs/ppo_planning.json``; ``--no-shipped`` leaves it out); ``--policy
NAME=PATH`` adds any policy zip with its sidecar. Scenarios :data:`SUITE` (``corridor``, ``gap``,
``obstacle_field``, ``paper_obstacles``), seeds 10**6 + k as the main benchmark.

Per run: ``success`` (the episode reached its end without a collision or divergence, and
the formation's centroid ended within :data:`GOAL_RADIUS` of the off-line plan's last
point), ``collision`` (with an obstacle or another robot), ``min_clearance`` [m] (the
closest any robot's footprint came to an obstacle), ``time_to_goal`` [s] (the first time
the centroid was within GOAL_RADIUS of that point, checked on every step but the episode's
last, whose state the auto-reset replaces; the plans are timed, so this shows a
formation held back, not a faster one), the formation errors ``IAE_P`` / ``IAE_S`` split
into ``in`` and ``out`` of the obstacle region (the plan's centroid within 2 m of an
obstacle: the same region for every method), the references' deviation from the off-line
plan (``deviation_P`` [m s], ``deviation_S``) and ``effort``. Summaries: success and
collision rates with Wilson 95 % intervals (:func:`agents.stats.wilson_ci95`), the others
as mean and 95 % t-interval (time to goal over the runs that reached it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.evaluation import TEST_SEED0, Method
from agents.stats import mean_ci95, wilson_ci95
from formation_env.envs.sb3 import make_vec_env
from formation_env.obstacles.scenes import SUITE as SCENE_SUITE
from formation_env.online import ONLINE_PLANNERS

__all__ = ["GOAL_RADIUS", "SUITE", "obstacle_rollout", "planner_method", "run_obstacle_suite",
           "suite_markdown"]

#: the obstacle scenarios (formation_env.obstacles.scenes: corridor, gap, obstacle_field, paper_obstacles)
SUITE = SCENE_SUITE
#: [m] the centroid this close to the off-line plan's last point has reached the goal
GOAL_RADIUS = 0.5
#: per-run metrics summarised as mean +- 95 % t-interval
MEAN_METRICS = ("min_clearance", "time_to_goal", "IAE_P_in", "IAE_P_out", "IAE_S_in", "IAE_S_out",
                "deviation_P", "deviation_S", "effort")


def planner_method(planner: str) -> Method:
    """The analytical on-line planner ``planner`` over the paper's control layer and
    adaptive compensation (a zero residual)."""
    ONLINE_PLANNERS.resolve(planner)
    kwargs = {"action_layer": "residual", "residual_base": "adaptive", "online_planner": planner}
    return Method(planner, kwargs, source={"online_planner": planner})


def obstacle_rollout(method: Method, scenario: str, num_seeds: int = 20, seed0: int = TEST_SEED0) -> dict:
    """Per-seed arrays (num_seeds,) of the suite's metrics for one method on one scenario
    (each formation's first episode; formation k seeded seed0 + k)."""
    venv = make_vec_env(num_seeds, scenario=scenario, **method.env_kwargs)
    venv.seed(seed0)
    obs = venv.reset()
    core, n = venv.core, num_seeds
    duration = core.max_cycles * core.dt
    goal = core.plan(np.full(n, duration))[0][:, :2]  # the off-line plan's last centroid
    keys = ("success", "collision", "min_clearance", "time_to_goal", "IAE_P_in", "IAE_P_out", "IAE_S_in",
            "IAE_S_out", "deviation_P", "deviation_S", "effort")
    out: dict[str, np.ndarray] = {k: np.full(n, np.nan) for k in keys}
    reached = np.full(n, np.nan)
    done_once = np.zeros(n, dtype=bool)
    method.reset_state()
    starts = np.ones(venv.num_envs, dtype=bool)
    while not done_once.all():
        obs, _, dones, infos = venv.step(method.act(obs, starts))
        starts = dones
        running = ~done_once
        centroid = core.signals["q"][:, :2]  # (after an auto-reset: the new episode's; masked below)
        near = running & ~dones[::3] & (np.hypot(*(centroid - goal).T) <= GOAL_RADIUS) & np.isnan(reached)
        reached[near] = core.steps[near] * core.dt
        for k in np.flatnonzero(dones[::3] & running):
            m = infos[3 * k]["episode_metrics"]
            truncated = infos[3 * k]["TimeLimit.truncated"]
            # (the step's outputs survive the auto-reset: a reset observes, it does not step)
            out["collision"][k] = float(core.outputs.collision[k])
            out["success"][k] = float(truncated and not np.isnan(reached[k]))
            out["min_clearance"][k] = m["min_clearance"]
            out["time_to_goal"][k] = reached[k]
            for p in ("P", "S"):
                out[f"IAE_{p}_in"][k] = m[f"IAE_{p}_region"]
                out[f"IAE_{p}_out"][k] = m[f"IAE_{p}"] - m[f"IAE_{p}_region"]
                out[f"deviation_{p}"][k] = m[f"deviation_{p}"]
            out["effort"][k] = m["effort"]
            done_once[k] = True
    return out


def summarise_suite(method: str, scenario: str, runs: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """One JSON row: rates with Wilson intervals, the rest as mean and 95 % t-interval."""
    n = len(runs["success"])
    row: dict[str, Any] = {"method": method, "scenario": scenario, "num_seeds": n}
    for rate in ("success", "collision"):
        k = int(np.nansum(runs[rate]))
        low, high = wilson_ci95(k, n)
        row[rate] = {"rate": k / n, "ci95": [low, high]}
    for m in MEAN_METRICS:
        values = runs[m][np.isfinite(runs[m])]
        if values.size:
            mean, ci = mean_ci95(values)
            row[m] = {"mean": mean, "ci95": ci, "n": int(values.size)}
        else:
            row[m] = {"mean": None, "ci95": None, "n": 0}
    return row


def run_obstacle_suite(methods: Mapping[str, Method], scenarios=SUITE, num_seeds: int = 20,
                       seed0: int = TEST_SEED0) -> list[dict[str, Any]]:
    """Rows for every (method, scenario)."""
    return [summarise_suite(name, sc, obstacle_rollout(m, sc, num_seeds, seed0))
            for name, m in methods.items() for sc in scenarios]


def _cell(v: dict, digits: int = 2) -> str:
    if v["mean"] is None:
        return "-"
    return f"{v['mean']:.{digits}f} ± {v['ci95']:.{digits}f}"


def suite_markdown(rows: list[dict[str, Any]]) -> str:
    """The suite's table (one line per scenario and method)."""
    head = ("| scenario | method | success [95 % CI] | collision | min clearance [m] | time to goal [s] | "
            "IAE_P in / out | IAE_S in / out | deviation P / S | effort |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    order = {s: i for i, s in enumerate(SUITE)}
    for r in sorted(rows, key=lambda r: order.get(r["scenario"], len(order))):
        s, c = r["success"], r["collision"]
        lines.append(
            f"| {r['scenario']} | {r['method']} | {s['rate']:.0%} [{s['ci95'][0]:.0%}, {s['ci95'][1]:.0%}] | "
            f"{c['rate']:.0%} | {_cell(r['min_clearance'])} | {_cell(r['time_to_goal'], 1)} | "
            f"{_cell(r['IAE_P_in'])} / {_cell(r['IAE_P_out'])} | {_cell(r['IAE_S_in'])} / "
            f"{_cell(r['IAE_S_out'])} | {_cell(r['deviation_P'])} / {_cell(r['deviation_S'])} | "
            f"{_cell(r['effort'])} |")
    return "\n".join(lines)
