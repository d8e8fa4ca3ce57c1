"""The test_robots benchmark split by robot set: which held-out robots each method copes with.

    python examples/robot_sets.py [--seeds 20]

For each robot set of the ``test_robots`` scenario (a scenario of that set alone, the same
randomisation otherwise), every baseline and shipped learned policy runs the benchmark's
test seeds; printed: mean IAE_P and IAE_S, and the paired difference to adaptive
compensation (same seeds) with its 95 % interval. Whether a set lies inside the
``train_robots`` distribution is printed with it (Pioneer 2 with computer does; see
formation_env/envs/scenarios.py).
"""

from __future__ import annotations

import argparse
import dataclasses

from agents.benchmark import LEARNED
from agents.evaluation import BASELINES, TEST_SEED0, load_method, paired_differences, rollout
from formation_env.envs.scenarios import SCENARIOS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=20, help="test seeds per robot set (default 20)")
    args = p.parse_args()
    base = SCENARIOS["test_robots"]
    methods = {name: load_method(name) for name in BASELINES}
    methods.update({name: load_method(str(path), name) for name, path in LEARNED.items()})
    print("| robot set | method | IAE_P | IAE_S | IAE_P - adaptive | IAE_S - adaptive |")
    print("|---|---|---|---|---|---|")
    for names in base.randomization.robot_sets:
        label = f"3 x {names[0]}" if len(names) == 1 else ", ".join(names)
        scenario = base.replace(name=f"test_robots[{label}]", randomization=dataclasses.replace(
            base.randomization, robot_sets=(names,)))
        runs = {name: rollout(m, scenario, args.seeds, TEST_SEED0) for name, m in methods.items()}
        for name, r in runs.items():
            d = paired_differences(r, runs["adaptive"])
            print(f"| {label} | {name} | {r['IAE_P'].mean():.2f} | {r['IAE_S'].mean():.2f} | "
                  f"{d['IAE_P']['mean']:+.3f} ± {d['IAE_P']['ci95']:.3f} | "
                  f"{d['IAE_S']['mean']:+.3f} ± {d['IAE_S']['ci95']:.3f} |")


if __name__ == "__main__":
    main()
