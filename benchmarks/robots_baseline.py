"""The paper's scheme for R robots (issue 15): IAE per robot vs R on the paper's path.

    python benchmarks/robots_baseline.py [--robots 3 4 6 8 12] [--side 1.0 0.5] [--json F] [--figures DIR]

Each run is ``baselines.reproduce.simulate(method, PaperSettings(), shape)``: the paper's
robots (Pioneer 3-DX with laser, a = 0.2 m, its actuator limits), kappa, compensator
gains and 40 % wrong estimates, on the paper's path (x = 0.2 t, y = 4 cos(pi t / 30), 60 s),
with R robots at the vertices of a regular R-gon of the given side held for the whole run
(at R = 3 the 1 m polygon is the paper's initial shape [1, 1, pi/3]; the paper's shape change
for R robots: ``--change``). Started in the desired formation at rest.

Printed per (R, side, compensation layer): IAE_P and IAE_S (baselines.metrics, the norm of
the pose error and of all 2R - 3 shape coordinates), the IAE of each robot's point of
interest against its desired point K^-1(q_des) (Ts sum_k ||h_i - h_i,des|| [m s]; mean and
worst over the robots), and the share of samples where some robot's command |u_ref| is at
or above u_max (0.75 m/s: the robot cannot follow).
Deterministic: no noise, one formation each (the numbers are the same on every run).
``--change``: the paper's shape change instead (the R-gon, a narrow wedge for
14 s < t < 46 s, the R-gon; steps, or ``--transition T`` [s] smoothsteps).
``--figures DIR``: Fig. 3's two panels (trajectory, errors) of every adaptive run (matplotlib).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from baselines.paper_config import PaperSettings
from baselines.reproduce import METHODS, Run, robot_params, simulate
from formation_env import geometry
from formation_env.files import atomic_write_text
from formation_env.planning import PAPER_SWITCH_TIMES, ClusterPlan, paper_plan


def polygon(robots: int, side: float) -> np.ndarray:
    """q[3:] of a regular R-gon of the given side [m]."""
    return geometry.regular_polygon(robots, side / (2.0 * np.sin(np.pi / robots)))


def changing(robots: int, side: float, s: PaperSettings) -> ClusterPlan:
    """The paper's shape change for R robots: the R-gon, a narrow wedge (half-opening 15 deg,
    arms of ``side`` spacing: betaF = pi/6, the paper's middle betaF) for 14 s < t < 46 s,
    then the R-gon again; steps, as the paper's."""
    shapes = [polygon(robots, side), geometry.wedge(robots, side, np.pi / 12), polygon(robots, side)]
    return ClusterPlan.scheduled(paper_plan(1), PAPER_SWITCH_TIMES, shapes, s.shape_transition)


def row(method: str, robots: int, side: float, s: PaperSettings, change: bool = False) -> tuple[dict, Run]:
    """One run's figures (see the module docstring), and the run."""
    run = simulate(method, s, changing(robots, side, s) if change else polygon(robots, side))
    k = run.t.size
    desired = geometry.inverse_n(run.q_des).reshape(k, robots, 2)
    err = np.linalg.norm(run.positions.reshape(k, robots, 2) - desired, axis=-1)
    per_robot = s.dt * err.sum(0)
    u_max = robot_params(s, robots).limits.u_max
    saturated = np.mean(np.any(np.abs(run.v_ref[..., 0]) >= u_max, axis=-1))  # asked for more than u_max
    return {"robots": robots, "side": side, "method": method, "shape_change": change, **run.metrics,
            "iae_robot_mean": float(per_robot.mean()), "iae_robot_max": float(per_robot.max()),
            "u_saturated": float(saturated)}, run


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=int, nargs="+", default=[3, 4, 6, 8, 12])
    p.add_argument("--side", type=float, nargs="+", default=[1.0, 0.5], help="polygon side [m]")
    p.add_argument("--json", help="also write the rows here")
    p.add_argument("--figures", help="write the adaptive runs' trajectory and error figures (PNG) here")
    p.add_argument("--change", action="store_true",
                   help="the paper's shape change: R-gon, a wedge for 14 s < t < 46 s, R-gon")
    p.add_argument("--transition", type=float, default=0.0,
                   help="shape transition [s] (0: the paper's steps; > 0 a smoothstep that long)")
    args = p.parse_args(argv)
    s = dataclasses.replace(PaperSettings(), shape_transition=args.transition)
    rows = []
    start = time.perf_counter()
    what = (f"regular polygon -> wedge (14 s) -> polygon (46 s), transitions {args.transition:g} s"
            if args.change else "regular polygon")
    print(f"R robots, {what}, paper's path (60 s); IAE [m s] (P, S: also rad s)")
    print(f"  {'R':>3} {'side':>5} {'method':<9} {'IAE_P':>7} {'IAE_S':>8} {'IAE/robot':>10} "
          f"{'worst':>7} {'u at max':>9}")
    for side in args.side:
        for robots in args.robots:
            for method in METHODS:
                r, run = row(method, robots, side, s, args.change)
                rows.append(r)
                if args.figures and method == "adaptive":
                    from baselines.figures import write_episode

                    name = f"r{robots}_side{side:g}" + ("_change" if args.change else "")
                    write_episode(run, f"with adaptive compensation, R = {robots}, {side:g} m sides",
                                  Path(args.figures) / f"{name}_trajectory.png",
                                  Path(args.figures) / f"{name}_errors.png")
                print(f"  {robots:>3} {side:>5.2f} {method:<9} {r['IAE_P']:7.2f} {r['IAE_S']:8.2f} "
                      f"{r['iae_robot_mean']:10.2f} {r['iae_robot_max']:7.2f} {100 * r['u_saturated']:8.1f}%",
                      flush=True)
    print(f"({time.perf_counter() - start:.1f} s)")
    if args.json:
        atomic_write_text(args.json, json.dumps({"settings": s.as_dict(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
