"""The obstacle scenes with R robots: how the adaptive baseline fares without and with the
reactive on-line planner, per robot count.

    python benchmarks/robots_obstacles.py [--robots 3 4 6 12] [--scenario corridor ...]
        [--formations 32] [--column index]

One episode of each of ``formations`` formations (seeded 0) per scenario, R and planner,
at the residual layer with a zero residual (the paper's controller with adaptive
compensation): the share that reached the time limit, that touched an obstacle, that had
two robots collide (a collision that is not an obstacle contact), the median closest
approach of any robot to an obstacle [m], and the IAE_P + IAE_S of the episodes that
reached the time limit. R > 3 holds the default shape (the regular polygon of 1 m sides);
the planner blends it to :func:`formation_env.online.column_shape`. ``--column index``
blends to the column with the followers in index order instead of their order along the
held shape (the first version's, for comparison; robots then cross during the blend).
Deterministic.
"""

from __future__ import annotations

import argparse
from unittest import mock

import numpy as np

from formation_env.envs import core as core_module
from formation_env.envs.core import FormationCore
from formation_env.online import column_shape

SCENES = ("corridor", "gap", "obstacle_field", "paper_obstacles")


def episodes(scenario: str, robots: int, planner: str, formations: int) -> dict[str, float]:
    """One episode per formation; the shares and medians the module docstring lists."""
    core = FormationCore(formations, scenario=scenario, action_layer="residual", online_planner=planner,
                         num_robots=robots)
    core.reset(seed=0)
    action, done = np.zeros((formations, robots, 2)), np.zeros(formations, dtype=bool)
    ends = {k: np.zeros(formations) for k in ("truncated", "hit", "collision", "min_clearance", "iae")}
    while not done.all():
        core.advance(action)
        out = core.outputs
        new = (out.terminated | out.truncated) & ~done
        if new.any():
            m = core.episode_metrics()
            ends["truncated"][new] = out.truncated[new]
            ends["hit"][new] = m["obstacle_collision"][new]
            ends["collision"][new] = out.collision[new] & (m["obstacle_collision"][new] == 0)
            ends["min_clearance"][new] = m["min_clearance"][new]
            ends["iae"][new] = m["IAE_P"][new] + m["IAE_S"][new]
            done |= new
    full = ends["truncated"] == 1
    return {"reached": full.mean(), "hit": ends["hit"].mean(), "robot_collision": ends["collision"].mean(),
            "min_clearance": float(np.median(ends["min_clearance"])),
            "iae": float(np.median(ends["iae"][full])) if full.any() else float("nan")}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=int, nargs="+", default=[3, 4, 6, 12])
    p.add_argument("--scenario", action="append", help=f"repeatable (default: {', '.join(SCENES)})")
    p.add_argument("--formations", type=int, default=32)
    p.add_argument("--column", choices=("held", "index"), default="held",
                   help="the followers' order in the column (default: along the held shape)")
    args = p.parse_args(argv)
    print(f"{args.formations} formations per row, one episode each, zero residual; column order: "
          f"{args.column}")
    print(f"{'scenario':<16} {'R':>3} {'planner':<9} {'reached':>8} {'obstacle':>9} {'robots':>7} "
          f"{'min clr [m]':>12} {'IAE_P+IAE_S':>12}")
    patch = (mock.patch.object(core_module, "column_shape", lambda r, held=None: column_shape(r))
             if args.column == "index" else mock.patch.object(core_module, "column_shape", column_shape))
    with patch:
        for scenario in args.scenario or SCENES:
            for r in args.robots:
                for planner in ("none", "reactive"):
                    e = episodes(scenario, r, planner, args.formations)
                    print(f"{scenario:<16} {r:>3} {planner:<9} {e['reached']:>8.0%} {e['hit']:>9.0%} "
                          f"{e['robot_collision']:>7.0%} {e['min_clearance']:>12.3f} {e['iae']:>12.2f}",
                          flush=True)


if __name__ == "__main__":
    main()
