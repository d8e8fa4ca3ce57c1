"""Environment throughput against the robot count R, next to VMAS navigation with as many agents.

    python benchmarks/robots_throughput.py [--robots 3 6 12 24] [--seconds 1] [--num-envs 4096]
        [--scenario train] [--layers residual ...] [--no-peers] [--json PATH]

For each R: ``formation_env.parallel_env(num_robots=R)`` steps/s at N = 1 (the dict API,
auto-reset) and ``make_vec_env(N, num_robots=R)`` env-steps/s (one env-step: a formation of
R robots advances Ts; R N robot slots, auto-reset, infos), both with random actions drawn up
front and one thread; VMAS ``navigation`` with ``n_agents=R`` (CPU, 1 torch thread, no
resets) at the same N and at N = 1, measured in the same run. Also robot-steps/s (env-steps
x R), the figure that says what the cost per robot does as R grows. Peers: ``pip install -e
".[bench]"``. Machines are shared: quote ratios of one run (and medians over runs).

VMAS navigation spawns its agents and goals in a 2 m x 2 m square by default; from R > 12
its rejection sampling does not finish (24 agents in 4096 envs were still spawning after
10 min), so there the square grows to keep 3 agents' density: ``world_spawning_x`` =
``world_spawning_y`` = sqrt(R / 3) m (R = 24: 2.83 m). The step's cost is the agents' and
lidars', not the layout's; the row says so.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from env_throughput import parallel_rate, vec_rate  # noqa: E402

from formation_env.files import atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=int, nargs="+", default=[3, 6, 12, 24])
    p.add_argument("--seconds", type=float, default=1.0, help="timing per figure [s]")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--scenario", default="train")
    p.add_argument("--layers", nargs="+", default=["velocity", "residual"])
    p.add_argument("--no-peers", action="store_true")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    if min(args.robots) < 3:
        raise SystemExit("--robots: R >= 3")
    result: dict = {"num_envs": args.num_envs, "scenario": args.scenario, "rows": []}
    head = (f"{'R':>3} {'layer':<10} {'N=1':>9} {'VMAS N=1':>9} {'ratio':>6}  "
            f"{'N=' + str(args.num_envs):>11} {'VMAS':>9} {'ratio':>6}  {'robot-steps/s':>13}")
    print(f"scenario {args.scenario}; steps/s (N = 1), env-steps/s (N = {args.num_envs}); VMAS navigation "
          f"with n_agents = R, 1 thread, this run")
    print(head)
    for r in args.robots:
        vm1 = vmn = None
        if not args.no_peers:
            import peers

            spawn = None if r <= 12 else (r / 3) ** 0.5  # (the default square cannot hold them)
            try:
                vm1 = peers.vmas_navigation_steps_per_sec(1, args.seconds, threads=1, n_agents=r, spawn=spawn)
                vmn = peers.vmas_navigation_steps_per_sec(args.num_envs, args.seconds, threads=1, n_agents=r,
                                                          spawn=spawn)
            except ImportError as exc:  # the bench extras are optional
                raise SystemExit(f"robots_throughput.py: {exc}; or run with --no-peers") from None
        for layer in args.layers:
            n1 = parallel_rate(args.seconds, layer, args.scenario, robots=r)
            nn = vec_rate(args.num_envs, args.seconds, layer, args.scenario, robots=r)
            row = {"robots": r, "layer": layer, "n1": n1, "nN": nn, "vmas_n1": vm1, "vmas_nN": vmn,
                   "robot_steps": nn * r, "vmas_spawn": None if r <= 12 else (r / 3) ** 0.5}
            result["rows"].append(row)
            ratio1 = f"{n1 / vm1:.1f}x" if vm1 else "-"
            ration = f"{nn / vmn:.1f}x" if vmn else "-"
            print(f"{r:>3} {layer:<10} {n1:>9,.0f} {vm1 or 0:>9,.0f} {ratio1:>6}  {nn:>11,.0f} "
                  f"{vmn or 0:>9,.0f} {ration:>6}  {nn * r:>13,.0f}", flush=True)
    if args.json:
        atomic_write_text(args.json, json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
