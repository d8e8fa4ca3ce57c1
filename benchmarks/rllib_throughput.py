"""RLlib PPO throughput: where an iteration of ``formation-env train --backend rllib`` goes.

    python benchmarks/rllib_throughput.py [--iterations 6] [--warmup 2] [--runners 1 2]
        [--address ADDR] [--num-envs 16] [--scenario train] [--layer residual]
        [--envs-per-runner E] [--env-seconds 3] [--json PATH]

For each env-runner count K of ``--runners`` the algorithm is built as the trainer builds it,
``agents.rllib_train.ppo_config(TrainConfig(scenario, layer, num_envs=...), K)`` (the
``num_envs`` formations split over the runners, each runner's share one vector env;
``--envs-per-runner E`` overrides ``num_envs_per_env_runner``, e.g. 1 to see what the
vectorisation buys; a training batch is ``n_steps`` x ``num_envs`` = 256 x 16 = 4096
formation steps), and ``algo.train()`` runs ``--iterations``
times; the first ``--warmup`` are dropped. Per K it prints the median over the kept
iterations of:

* sampled env-steps/s: formation steps sampled in the iteration (the difference of
  ``result["env_runners"]["num_env_steps_sampled_lifetime"]``) / the sampling time
  (``env_runner_sampling_timer``); x3 for robot steps; "per runner" is that / K;
* the same steps over the whole iteration's wall time (``algo.train()`` timed here);
* the learner's (``learner_update_timer``) and the sampling's share of that wall time;
* the split inside a runner: our raw env (``benchmarks.env_throughput.parallel_rate``,
  one ``parallel_env`` at N = 1, same layer/scenario, timed in this run before Ray starts
  and after the last K) as a share of a runner's time per sampled step, RLlib's own
  ``env_step_timer`` (our env behind its ``ParallelPettingZooEnv`` and vector-env wrappers),
  module inference and the two connector pipelines (RLlib's per-step timers, each one
  step of a runner's vector env, so divided by its envs per runner; these are
  EMAs over the last ~100 steps of the iteration, mean over the runners), and the rest
  (episode bookkeeping); the runners' CPU time and the time they spent inside ``sample()``
  (both measured in the runner processes) as shares of the sampling time, the gap being
  the driver's round trips (one ``sample()`` call of ``rollout_fragment_length`` steps per
  runner per round) and the transfer of the episodes to the driver.

Timers: in Ray 2.61 the values under ``result["timers"]`` are exponential moving averages
over the iterations (``MetricsLogger.log_time`` defaults to ``reduce="ema"``,
``ema_coeff=0.01``, never reset), not per-iteration values: after a 20 s first iteration
a 10 s one still reads ~19.8 s. The script reads each timer's coefficient ``c`` from the
algorithm's metrics logger and backs the per-iteration value out of two successive results,
``x_t = (ema_t - (1 - c) ema_{t-1}) / c`` (exact for the first iteration, whose EMA is its
value); a timer without a coefficient is taken as a per-iteration value. The check is
printed per iteration: the backed-out ``training_iteration`` timer over the wall time of
``algo.train()`` measured here (~1.00; the raw EMA over it is printed too).

``--address ADDR`` joins a running cluster (``ray start --head --port 6390`` and
``ray start --address HOST:6390``) instead of starting a local Ray; the placement of the
driver (where the learner runs: ``num_learners`` = 0) and of each runner is printed
(node ids). Ray's startup (``ray.init``) and each algorithm's build time are printed too.

The machine is shared: quote medians over runs and ratios, not absolute rates.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from env_throughput import parallel_rate  # noqa: E402

from agents.rllib_train import per_iteration, ppo_config, timer_coefficients  # noqa: E402
from agents.runs import TrainConfig  # noqa: E402

# RLlib's per-step timers inside an env runner (result["env_runners"]), seconds per env step
_STEP_TIMERS = {"env_step": ("env_step_timer",),
                "inference": ("rlmodule_inference_timer",),
                "env_to_module": ("env_to_module_connector", "connector_pipeline_timer"),
                "module_to_env": ("module_to_env_connector", "connector_pipeline_timer")}


def _instrument(runner: Any) -> str:
    """In a runner process: wrap its ``sample()`` to add up the time spent inside it (and the
    pickled size of its first return, the episodes sent to the driver); its node id."""
    import ray

    if not hasattr(runner, "_bench"):
        state = runner._bench = {"wall": 0.0, "calls": 0, "bytes": None, "steps": None}
        inner = runner.sample

        def sample(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            out = inner(*args, **kwargs)
            state["wall"] += time.perf_counter() - start
            state["calls"] += 1
            if state["bytes"] is None:  # once, in the first (warm-up) iteration
                state["bytes"] = len(ray.cloudpickle.dumps(out))
                state["steps"] = sum(len(e) for e in out)
            return out

        runner.sample = sample
    return ray.get_runtime_context().get_node_id()


def _probe(runner: Any) -> tuple[float, int, float]:
    """In a runner process: (seconds inside sample() so far, its calls, process CPU s)."""
    return runner._bench["wall"], runner._bench["calls"], time.process_time()


def _step_timers(env_runners: dict) -> dict[str, float | None]:
    out = {}
    for name, path in _STEP_TIMERS.items():
        value: Any = env_runners
        for key in path:
            value = value.get(key) if isinstance(value, dict) else None
        out[name] = float(value) if isinstance(value, (int, float)) else None
    return out


def _median(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(values) if values else None


def run_k(k: int, args: argparse.Namespace, raw_rate: float) -> dict:
    """Build the algorithm with K runners, train ``args.iterations`` times; the figures."""
    import ray

    cfg = TrainConfig(scenario=args.scenario, layer=args.layer, num_envs=args.num_envs).validated()
    config = ppo_config(cfg, k)
    if args.envs_per_runner:  # else the trainer's split of num_envs over the runners
        config = config.env_runners(num_envs_per_env_runner=args.envs_per_runner)
    envs = config.num_envs_per_env_runner  # RLlib's per-step timers time one step of all of them
    load0 = os.getloadavg()[0]
    start = time.perf_counter()
    algo = config.build_algo()
    build_s = time.perf_counter() - start
    group = algo.env_runner_group
    nodes = group.foreach_env_runner(_instrument, local_env_runner=False)
    driver = ray.get_runtime_context().get_node_id()
    print(f"\nK = {k} env runner(s): built in {build_s:.1f} s; batch {config.train_batch_size_per_learner} "
          f"formation steps (fragment {config.rollout_fragment_length}); learner in the driver on node "
          f"{driver[:8]}; runners on {', '.join(n[:8] for n in nodes)}"
          f"{' (driver node)' if set(nodes) == {driver} else ''}")
    rows, prev_raw, prev_steps = [], {}, 0
    prev_probe = group.foreach_env_runner(_probe, local_env_runner=False)
    for it in range(args.iterations):
        cpu0, t0 = time.process_time(), time.perf_counter()
        result = algo.train()
        wall = time.perf_counter() - t0
        driver_cpu = time.process_time() - cpu0
        probe = group.foreach_env_runner(_probe, local_env_runner=False)
        raw = {key: float(v) for key, v in result["timers"].items() if isinstance(v, (int, float))}
        coeffs = timer_coefficients(algo)  # (the timers exist once train() has run)
        if it == 0:
            print(f"  timer EMA coefficients (None: a per-iteration value): {coeffs}")
        timers = per_iteration(raw, prev_raw, coeffs)
        prev_raw = raw
        env_runners = result["env_runners"]
        lifetime = int(env_runners["num_env_steps_sampled_lifetime"])
        steps, prev_steps = lifetime - prev_steps, lifetime
        sampling, learner = timers["env_runner_sampling_timer"], timers["learner_update_timer"]
        in_sample = sum(p[0] - q[0] for p, q in zip(probe, prev_probe, strict=True))
        calls = sum(p[1] - q[1] for p, q in zip(probe, prev_probe, strict=True))
        runner_cpu = sum(p[2] - q[2] for p, q in zip(probe, prev_probe, strict=True))
        prev_probe = probe
        per_step = k * sampling / steps  # a runner's seconds per step it sampled
        step_timers = _step_timers(env_runners)
        row = {"iteration": it, "kept": it >= args.warmup, "wall_s": wall, "steps": steps,
               "envs_per_runner": envs,
               "timers_ema": raw, "timers": timers, "driver_cpu_s": driver_cpu, "sample_calls": calls,
               "runner_in_sample_s": in_sample, "runner_cpu_s": runner_cpu, "step_timers_s": step_timers,
               "sampled_rate": steps / sampling, "iteration_rate": steps / wall,
               "per_runner_rate": steps / sampling / k, "learner_share": learner / wall,
               "sampling_share": sampling / wall, "raw_env_share": 1.0 / raw_rate / per_step,
               "in_sample_share": in_sample / (k * sampling), "runner_cpu_share": runner_cpu / (k * sampling),
               "driver_cpu_share": driver_cpu / wall}
        for name, value in step_timers.items():
            row[f"{name}_share"] = value / envs / per_step if value is not None else None
        known = [row[f"{n}_share"] for n in _STEP_TIMERS]
        row["bookkeeping_share"] = 1.0 - sum(known) if None not in known else None
        rows.append(row)
        print(f"  it {it}{'' if row['kept'] else ' (warm-up)'}: wall {wall:.2f} s; timers as reported "
              f"(EMA) iter {raw.get('training_iteration', 0):.2f} sampling "
              f"{raw.get('env_runner_sampling_timer', 0):.2f} learner "
              f"{raw.get('learner_update_timer', 0):.2f}; per iteration: iter "
              f"{timers['training_iteration']:.2f} (/wall "
              f"{timers['training_iteration'] / wall:.3f}; EMA/wall {raw['training_iteration'] / wall:.2f}) "
              f"sampling {sampling:.2f} learner {learner:.2f} sync {timers.get('synch_weights', 0):.3f}; "
              f"{steps} steps, {calls} sample() calls; runners in sample() {in_sample:.2f} s, CPU "
              f"{runner_cpu:.2f} s; driver CPU {driver_cpu:.2f} s", flush=True)
    sizes = group.foreach_env_runner(lambda r: (r._bench["bytes"], r._bench["steps"]), local_env_runner=False)
    start = time.perf_counter()
    algo.stop()
    stop_s = time.perf_counter() - start
    kept = [r for r in rows if r["kept"]] or rows
    medians = {key: _median(kept, key) for key in (
        "wall_s", "steps", "sampled_rate", "iteration_rate", "per_runner_rate", "learner_share",
        "sampling_share", "raw_env_share", "env_step_share", "inference_share", "env_to_module_share",
        "module_to_env_share", "bookkeeping_share", "in_sample_share", "runner_cpu_share",
        "driver_cpu_share")}
    medians["sampling_s"] = _median([{"v": r["timers"]["env_runner_sampling_timer"]} for r in kept], "v")
    medians["learner_s"] = _median([{"v": r["timers"]["learner_update_timer"]} for r in kept], "v")
    return {"k": k, "build_s": build_s, "stop_s": stop_s, "driver_node": driver, "runner_nodes": nodes,
            "ema_coeffs": coeffs, "episode_bytes_per_sample_call": [s[0] for s in sizes],
            "steps_per_sample_call": [s[1] for s in sizes], "loadavg_1min": [load0, os.getloadavg()[0]],
            "iterations": rows, "median": medians}


def _pct(value: float | None) -> str:
    return f"{100 * value:.0f}%" if value is not None else "-"


def print_tables(out: dict) -> None:
    raw = out["raw_env_rate"]
    kept = out["iterations"] - out["warmup"]
    print(f"\nmedians over {kept} kept iteration(s) (of {out['iterations']}); raw env (parallel_env N=1, "
          f"{out['layer']}/{out['scenario']}) {raw:,.0f} steps/s (before Ray {out['raw_env_rates'][0]:,.0f}, "
          f"after {out['raw_env_rates'][1]:,.0f}); ray.init {out['ray_init_s']:.1f} s; "
          f"{'cluster ' + out['address'] if out['address'] else 'local Ray'}, {len(out['nodes'])} node(s)")
    print(f"  {'K':>2} {'build s':>7} {'iter s':>6} {'smp s':>6} {'lrn s':>6} {'env st/s':>8} "
          f"{'robot st/s':>10} {'/runner':>7} {'over iter':>9} {'learner':>7} {'sampling':>8}  "
          f"{'x vs K=' + str(out['ks'][0]):>8}")
    base = out["per_k"][0]["median"]
    for r in out["per_k"]:
        m = r["median"]
        print(f"  {r['k']:>2} {r['build_s']:>7.1f} {m['wall_s']:>6.2f} {m['sampling_s']:>6.2f} "
              f"{m['learner_s']:>6.2f} {m['sampled_rate']:>8,.0f} {3 * m['sampled_rate']:>10,.0f} "
              f"{m['per_runner_rate']:>7,.0f} {m['iteration_rate']:>9,.0f} {_pct(m['learner_share']):>7} "
              f"{_pct(m['sampling_share']):>8}  {m['iteration_rate'] / base['iteration_rate']:>7.2f}x")
    print("\n  a runner's time per sampled step (shares; RLlib step timers are EMAs over ~100 steps) and the "
          "sampling phase's use of the runners")
    print(f"  {'K':>2} {'ms/step':>7} {'raw env':>7} {'env_step':>8} {'infer':>6} {'env2mod':>7} "
          f"{'mod2env':>7} {'rest':>5}  {'in sample()':>11} {'runner CPU':>10} {'driver CPU/iter':>15}  "
          f"{'KB/call':>7}  nodes")
    for r in out["per_k"]:
        m = r["median"]
        kb = [b / 1024 for b in r["episode_bytes_per_sample_call"] if b]
        print(f"  {r['k']:>2} {1000 / m['per_runner_rate']:>7.2f} {_pct(m['raw_env_share']):>7} "
              f"{_pct(m['env_step_share']):>8} {_pct(m['inference_share']):>6} "
              f"{_pct(m['env_to_module_share']):>7} "
              f"{_pct(m['module_to_env_share']):>7} {_pct(m['bookkeeping_share']):>5}  "
              f"{_pct(m['in_sample_share']):>11} {_pct(m['runner_cpu_share']):>10} "
              f"{_pct(m['driver_cpu_share']):>15}  {statistics.mean(kb) if kb else 0:>7.0f}  "
              f"driver {r['driver_node'][:8]}, runners {', '.join(n[:8] for n in r['runner_nodes'])}")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iterations", type=int, default=6, help="algo.train() calls per K")
    p.add_argument("--warmup", type=int, default=2, help="first iterations dropped from the medians")
    p.add_argument("--runners", type=int, nargs="+", default=[1, 2], help="env runner counts K (>= 1)")
    p.add_argument("--address", help="join this Ray cluster (e.g. 127.0.0.1:6390) instead of a local Ray")
    p.add_argument("--num-envs", type=int, default=TrainConfig.num_envs,
                   help="TrainConfig.num_envs: formations per training batch factor (batch = n_steps x this)")
    p.add_argument("--scenario", default="train")
    p.add_argument("--layer", default="residual")
    p.add_argument("--envs-per-runner", type=int, default=0,
                   help="num_envs_per_env_runner (default 0: the trainer's, num_envs split over the runners)")
    p.add_argument("--env-seconds", type=float, default=3.0, help="timing of the raw env, each time [s]")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    if args.iterations < 1 or not 0 <= args.warmup < args.iterations or min(args.runners) < 1:
        p.error("need iterations >= 1, 0 <= warmup < iterations and runners >= 1")
    raw_before = parallel_rate(args.env_seconds, args.layer, args.scenario)
    import ray

    start = time.perf_counter()
    # "local": a fresh Ray; ray.init() alone would join (or wait for) a `ray start` cluster of this machine
    ray.init(address=args.address or "local", include_dashboard=False, log_to_driver=False)
    init_s = time.perf_counter() - start
    nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
    where = "joined " + args.address if args.address else "local"
    print(f"ray {ray.__version__}: ray.init {init_s:.1f} s ({where}), nodes "
          f"{', '.join(n[:8] for n in nodes)}, CPUs {ray.cluster_resources().get('CPU')}; raw env "
          f"{raw_before:,.0f} steps/s", flush=True)
    try:
        per_k = [run_k(k, args, raw_before) for k in args.runners]
        raw_after = parallel_rate(args.env_seconds, args.layer, args.scenario)
    finally:
        ray.shutdown()
    raw_rate = (raw_before + raw_after) / 2
    for r in per_k:  # the raw env's share against the mean of both timings
        for row in r["iterations"]:
            row["raw_env_share"] *= raw_before / raw_rate
        r["median"]["raw_env_share"] = _median([x for x in r["iterations"] if x["kept"]], "raw_env_share")
    out = {"ray": ray.__version__, "address": args.address, "nodes": nodes, "ray_init_s": init_s,
           "scenario": args.scenario, "layer": args.layer, "num_envs": args.num_envs,
           "iterations": args.iterations, "warmup": args.warmup, "ks": args.runners,
           "raw_env_rates": [raw_before, raw_after], "raw_env_rate": raw_rate, "per_k": per_k}
    print_tables(out)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    main()
