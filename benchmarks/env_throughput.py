"""Environment throughput per scenario, side by side with the peers in one run.

    python benchmarks/env_throughput.py [--seconds 2] [--num-envs 4096] [--no-peers | --paired]
        [--scenario NAME ...] [--all-scenarios] [--layers velocity ...] [--noise-method M]
        [--num-threads T] [--json PATH]

* single env: ``formation_env.parallel_env`` steps/s (one step = all 3 agents act once,
  dict API included, auto-reset on episode end) against mpe2 ``simple_spread_v3``
  (3 agents, the same loop); random actions drawn up front for both;
* batched: ``formation_env.envs.sb3.make_vec_env(N)`` env-steps/s (one env-step = one formation
  of 3 robots advances Ts; the VecEnv does 3 N robot slots) against VMAS ``navigation``
  (3 agents, CPU, 1 torch thread, same N; ours is single-threaded too), random actions
  drawn up front for both. Peers: ``pip install -e ".[bench]"`` (mpe2, vmas).

``--scenario`` (repeatable) picks the scenarios (default: ``paper``); ``--all-scenarios``
runs paper, train and every test_* scenario of :data:`formation_env.envs.scenarios.SCENARIOS`.
``--num-threads T`` runs the batched env with ``num_threads=T`` (its step kernel over T
formation ranges at once; default 1; VMAS keeps its one torch thread, so quote such a
ratio as "T threads vs 1").
The peers are measured once per run (their task does not change with our scenario) and
every ratio is to that same-run figure. ``--paired`` instead times each of our figures
against its peer in alternating windows (``--pairs K`` pairs, default 5, of ``seconds / K``
each side, the order swapped every pair) and quotes the median of the per-pair ratios: on a
shared host whose load drifts over a run's minutes, the ratio then compares the two under
the same load. Beside it, the lowest and highest per-pair ratio: taking the pairs as
independent draws (of any distribution), the median per-pair ratio lies between them with
probability 1 - 2 / 2^K (K = 5: 94 %; K = 7: 98 %), so a target inside that range is within
the run's noise, neither met nor missed by it.
Figures are medians over several windows; the machine is shared, so quote ratios (and
medians over runs), not absolute rates.

    python benchmarks/env_throughput.py --paired [--pairs 7] [--scenario NAME ...] [--all-scenarios]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sim_throughput import _median_rate  # noqa: E402

import formation_env  # noqa: E402
from formation_env.envs.sb3 import make_vec_env  # noqa: E402
from formation_env.envs.scenarios import SCENARIOS  # noqa: E402
from formation_env.sim.constants import DEFAULT_NOISE_METHOD, NOISE_METHODS  # noqa: E402

_POOL = 64  # random action sets sampled up front and cycled through, as for the peers
LAYERS = ("velocity", "compensation", "residual")


def parallel_stepper(layer: str, scenario: str = "paper", noise: str = DEFAULT_NOISE_METHOD,
                     robots: int = 3) -> tuple[Callable[[], int], Callable[[], None]]:
    """(step, close) of one ``parallel_env`` of ``robots`` robots, auto-reset when the
    episode ends; ``step`` returns the env-steps done (1)."""
    kwargs = {"num_robots": robots} if robots != 3 else {}  # (the default: any version)
    env = formation_env.parallel_env(action_layer=layer, scenario=scenario, noise_method=noise, **kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents}
            for _ in range(_POOL)]
    count = 0

    def step() -> int:
        nonlocal count
        if not env.agents:
            env.reset()
        env.step(pool[count % _POOL])
        count += 1
        return 1

    return step, env.close


def vec_stepper(n: int, layer: str, scenario: str = "paper", noise: str = DEFAULT_NOISE_METHOD,
                threads: int = 1, robots: int = 3) -> tuple[Callable[[], int], Callable[[], None]]:
    """(step, close) of ``make_vec_env(n)`` (SB3 auto-reset and infos included); ``step``
    returns the env-steps done (``n``: one env-step, a formation of ``robots`` robots
    advancing Ts)."""
    kwargs = {"num_threads": threads} if threads != 1 else {}  # (the defaults: any version)
    if robots != 3:
        kwargs["num_robots"] = robots
    venv = make_vec_env(n, action_layer=layer, scenario=scenario, noise_method=noise, **kwargs)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (robots * n, 2)).astype(np.float32) for _ in range(8)]
    count = 0

    def step() -> int:
        nonlocal count
        venv.step(pool[count % len(pool)])  # auto-resets every 600 steps, as in training
        count += 1
        return n

    return step, venv.close


def _rate(stepper: tuple[Callable[[], int], Callable[[], None]], seconds: float) -> float:
    step, close = stepper
    try:
        return _median_rate(step, seconds, 5)
    finally:
        close()


def parallel_rate(seconds: float, layer: str, scenario: str = "paper",
                  noise: str = DEFAULT_NOISE_METHOD, robots: int = 3) -> float:
    """Median steps/s of one ``parallel_env`` (:func:`parallel_stepper`)."""
    return _rate(parallel_stepper(layer, scenario, noise, robots), seconds)


def vec_rate(n: int, seconds: float, layer: str, scenario: str = "paper", noise: str = DEFAULT_NOISE_METHOD,
             threads: int = 1, robots: int = 3) -> float:
    """Median env-steps/s of ``make_vec_env(n)`` (:func:`vec_stepper`)."""
    return _rate(vec_stepper(n, layer, scenario, noise, threads, robots), seconds)


def coverage(pairs: int) -> float:
    """The confidence of [lowest, highest] of ``pairs`` independent per-pair ratios as an
    interval for their median: 1 - 2 / 2^pairs."""
    return 1.0 - 2.0 * 0.5 ** pairs


def paired_rates(ours: Callable[[], int], peer: Callable[[], int], seconds: float, pairs: int = 5,
                 clock: Callable[[], float] = time.perf_counter) -> dict[str, float]:
    """Our env and a peer timed in alternating windows of ``seconds / (2 pairs)`` each (the
    order swapped every pair: ours-peer, peer-ours, ...), so both see the same load: the
    medians of our rates, of the peer's and of the per-pair ratios ours / peer (the
    figure to quote; a run's load drifting between its first and last minute moves it
    less than a ratio to one peer figure taken at the start), and the lowest and highest
    per-pair ratio (``low``, ``high``: a distribution-free interval for the median ratio,
    of confidence ``coverage`` = 1 - 2 / 2^pairs). ``ours``, ``peer``: called repeatedly,
    each returning the env-steps it did; one warm-up call each first."""
    from peers import _windows  # (no peer package needed: the window timer only)

    window = seconds / (2 * pairs)
    ours(), peer()
    mine, theirs = [], []
    for k in range(pairs):
        for which in ((ours, peer) if k % 2 == 0 else (peer, ours)):
            (mine if which is ours else theirs).append(_windows(which, window, 1, clock)[0])
    ratios = [a / b for a, b in zip(mine, theirs, strict=True)]
    return {"ours": statistics.median(mine), "peer": statistics.median(theirs),
            "ratio": statistics.median(ratios), "low": min(ratios), "high": max(ratios),
            "coverage": coverage(pairs)}


def scenario_names(args: argparse.Namespace) -> list[str]:
    """The scenarios asked for, in order, each once (default: paper)."""
    if args.all_scenarios:
        names = ["paper", "train", *(s for s in SCENARIOS if s.startswith("test_"))]
    else:
        names = args.scenario or ["paper"]
    unknown = [s for s in names if s not in SCENARIOS]
    if unknown:
        raise SystemExit(f"unknown scenario(s) {unknown}; known: {', '.join(SCENARIOS)}")
    return list(dict.fromkeys(names))


def _ratio(ours: float, peer: float | None) -> str:
    return f"{ours / peer:.2f}x" if peer else "-"


def _peer_steppers(num_envs: int) -> tuple[tuple, tuple]:
    """(mpe2, VMAS) steppers (peers.py), or SystemExit naming the missing extra."""
    import peers

    try:
        mpe = peers.mpe2_stepper()
        try:
            return mpe, peers.vmas_stepper(num_envs, threads=1)
        except BaseException:
            mpe[1]()
            raise
    except ImportError as exc:  # the bench extras are optional: one line, not a traceback
        raise SystemExit(f"env_throughput.py: {exc}; or run with --no-peers") from None


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=2.0, help="timing per figure [s]")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--no-peers", action="store_true")
    p.add_argument("--paired", action="store_true",
                   help="time each figure in windows alternating with its peer's; ratio = median per pair")
    p.add_argument("--pairs", type=int, default=None,
                   help="--paired: window pairs per figure (default 5, >= 3; the range of the per-pair "
                   "ratios is an interval of confidence 1 - 2 / 2^pairs for the median ratio)")
    p.add_argument("--scenario", action="append", help="scenario to time (repeatable; default paper)")
    p.add_argument("--all-scenarios", action="store_true", help="paper, train and every test_* scenario")
    p.add_argument("--layers", nargs="+", choices=LAYERS, default=list(LAYERS))
    p.add_argument("--noise-method", choices=NOISE_METHODS, default=DEFAULT_NOISE_METHOD,
                   help="the envs' noise_method (default: the library's)")
    p.add_argument("--num-threads", type=int, default=1, help="the batched env's num_threads")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    if args.paired and args.no_peers:
        p.error("--paired times the peers: it cannot go with --no-peers")
    if args.pairs is not None and not args.paired:
        p.error("--pairs is for --paired (the unpaired run times each figure once)")
    if args.pairs is None:
        args.pairs = 5
    if args.pairs < 3:
        p.error(f"--pairs must be >= 3 (two pairs give no interval), got {args.pairs}")
    names = scenario_names(args)
    if args.paired:
        return _main_paired(args, names)
    mpe = vmas = None
    if not args.no_peers:
        import peers

        try:
            mpe = peers.mpe2_simple_spread_steps_per_sec(args.seconds)
            vmas = peers.vmas_navigation_steps_per_sec(args.num_envs, args.seconds, threads=1)
        except ImportError as exc:  # the bench extras are optional: one line, not a traceback
            raise SystemExit(f"env_throughput.py: {exc}; or run with --no-peers") from None
        print(f"peers (this run): mpe2 simple_spread_v3 N=1 {mpe:,.0f} steps/s, VMAS navigation "
              f"N={args.num_envs} 1 thread {vmas:,.0f} env-steps/s")
    result: dict = {"mpe2": mpe, "vmas": vmas, "num_envs": args.num_envs,
                    "num_threads": args.num_threads, "scenarios": {}}
    for name in names:
        rows = result["scenarios"][name] = {}
        print(f"\nscenario {name}: median steps/s (ratio to the peer of this run)")
        print(f"  {'layer':<13} {'N=1':>9} {'vs mpe2':>8}  {f'N={args.num_envs}':>11} {'vs VMAS':>8}")
        for layer in args.layers:
            r1 = parallel_rate(args.seconds, layer, name, args.noise_method)
            rn = vec_rate(args.num_envs, args.seconds, layer, name, args.noise_method, args.num_threads)
            rows[layer] = {"n1": r1, "nN": rn}
            print(f"  {layer:<13} {r1:>9,.0f} {_ratio(r1, mpe):>8}  {rn:>11,.0f} {_ratio(rn, vmas):>8}",
                  flush=True)
    _write(args.json, result)
    return result


def _main_paired(args: argparse.Namespace, names: list[str]) -> dict:
    """--paired: every figure timed against its peer in alternating windows (paired_rates);
    the peers are built once and kept for the run."""
    mpe, vmas = _peer_steppers(args.num_envs)
    result: dict = {"paired": True, "pairs": args.pairs, "coverage": coverage(args.pairs),
                    "num_envs": args.num_envs, "num_threads": args.num_threads, "scenarios": {}}
    try:
        for name in names:
            rows = result["scenarios"][name] = {}
            print(f"\nscenario {name}: median steps/s, ours and the peer in alternating windows "
                  f"(ratio: median per pair [lowest-highest of {args.pairs} pairs: "
                  f"{100 * result['coverage']:.0f} % interval])")
            print(f"  {'layer':<13} {'N=1':>9} {'mpe2':>7} {'ratio':>20}  {f'N={args.num_envs}':>11} "
                  f"{'VMAS':>9} {'ratio':>20}")
            for layer in args.layers:
                ours = parallel_stepper(layer, name, args.noise_method)
                try:
                    one = paired_rates(ours[0], mpe[0], 2 * args.seconds, args.pairs)
                finally:
                    ours[1]()
                ours = vec_stepper(args.num_envs, layer, name, args.noise_method, args.num_threads)
                try:
                    many = paired_rates(ours[0], vmas[0], 2 * args.seconds, args.pairs)
                finally:
                    ours[1]()
                rows[layer] = {"n1": one["ours"], "n1_peer": one["peer"], "n1_ratio": one["ratio"],
                               "n1_ratio_range": [one["low"], one["high"]],
                               "nN": many["ours"], "nN_peer": many["peer"], "nN_ratio": many["ratio"],
                               "nN_ratio_range": [many["low"], many["high"]]}
                print(f"  {layer:<13} {one['ours']:>9,.0f} {one['peer']:>7,.0f} {_ranged(one):>20}  "
                      f"{many['ours']:>11,.0f} {many['peer']:>9,.0f} {_ranged(many):>20}", flush=True)
    finally:
        mpe[1]()
        vmas[1]()
    _write(args.json, result)
    return result


def _ranged(rates: dict[str, float]) -> str:
    """A paired ratio with its per-pair range: "10.42x [9.81-11.02]"."""
    return f"{rates['ratio']:.2f}x [{rates['low']:.2f}-{rates['high']:.2f}]"


def _write(path: Path | None, result: dict) -> None:
    """The figures as JSON, written whole (a temporary file renamed) or not at all."""
    if path is None:
        return
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(path)


if __name__ == "__main__":
    main()
