"""numba's atomic reference counts in the env step: NRT_incref / NRT_decref calls per formation.

    python benchmarks/refcounts.py [--layer compensation] [--scenario train] [--steps 4]

Needs gdb (Linux). Starts a child that steps ``make_vec_env(4096)`` with random actions,
attaches gdb to it with breakpoints on ``NRT_incref``, ``NRT_decref`` and the compiled
``env_step``'s entry (called twice a VecEnv step: the step, then the restarted formations'
observation), counts the refcount calls of ``--steps`` whole VecEnv steps and prints them
per formation and step, with the busiest call sites (offsets into env_step's code). Each
breakpoint hit costs gdb ~0.3 ms, so this takes ~1 min; timings here mean nothing, only
the counts.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time

N = 4096

_GDB = textwrap.dedent("""
    import collections, gdb
    counts, entries, last = collections.Counter(), [0], 1 + 2 * {steps}
    base = {base}
    class Count(gdb.Breakpoint):
        def stop(self):
            if entries[0] >= 1:  # from the first step's start: whole steps only
                ra = int(gdb.parse_and_eval("*(unsigned long*)$rsp"))
                counts[(self.location, ra - base)] += 1
            return False
    class Entry(gdb.Breakpoint):
        def stop(self):
            entries[0] += 1
            return entries[0] == last
    Entry("*" + hex(base))
    Count("NRT_incref")
    Count("NRT_decref")
    gdb.execute("continue")
    print("RESULT", {steps}, sum(counts.values()))
    for (name, offset), c in counts.most_common(8):
        print("SITE", name, offset, c)
""")


def _drive(layer: str, scenario: str, ready: str) -> None:
    """The child: step for ever; write env_step's native address to ``ready`` once warm."""
    import numpy as np

    from formation_env.envs import kernels as K
    from formation_env.envs.sb3 import make_vec_env

    env = make_vec_env(N, scenario=scenario, action_layer=layer)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32) for _ in range(8)]
    for i in range(50):
        env.step(actions[i % 8])
    (cres,) = K.env_step.overloads.values()
    address = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    with open(ready + ".tmp", "w") as f:
        f.write(str(address))
    os.replace(ready + ".tmp", ready)  # whole or not at all: the parent polls for it
    i = 0
    while True:
        env.step(actions[i % 8])
        i += 1


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--layer", default="compensation", choices=("velocity", "compensation", "residual"))
    p.add_argument("--scenario", default="train")
    p.add_argument("--steps", type=int, default=4, help="whole VecEnv steps to count (1-20)")
    p.add_argument("--drive", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.drive:
        _drive(a.layer, a.scenario, a.drive)
        return
    if shutil.which("gdb") is None:
        p.error("gdb not found: this benchmark attaches gdb to a child process")
    if not 1 <= a.steps <= 20:
        p.error(f"--steps must be in 1..20, got {a.steps}")
    with tempfile.TemporaryDirectory() as tmp:
        ready = os.path.join(tmp, "address")
        child = subprocess.Popen([sys.executable, __file__, "--layer", a.layer, "--scenario", a.scenario,
                                  "--drive", ready])
        try:
            while not os.path.exists(ready):
                if child.poll() is not None:
                    sys.exit(f"the stepping child exited with {child.returncode}")
                time.sleep(0.5)
            script = os.path.join(tmp, "count.py")
            with open(script, "w") as f:
                f.write(_GDB.format(steps=a.steps, base=open(ready).read()))
            out = subprocess.run(["gdb", "-p", str(child.pid), "-batch", "-x", script], capture_output=True,
                                 text=True).stdout
        finally:
            child.kill()
            child.wait()
    lines = [line.split() for line in out.splitlines() if line.startswith(("RESULT", "SITE"))]
    if not lines or lines[0][0] != "RESULT":
        sys.exit("gdb gave no counts (ptrace not permitted? try as the process's owner, or root)")
    steps, total = int(lines[0][1]), int(lines[0][2])
    print(f"env_step, {a.layer} layer, {a.scenario}, N = {N}: {total} refcount calls in {steps} VecEnv steps")
    print(f"  {total / steps / N:.2f} NRT_incref + NRT_decref calls per formation and step")
    for _, name, offset, c in lines[1:]:
        print(f"  {name:10s} env_step+{offset:>7s}  {int(c) / steps / N:.2f} per formation and step")


if __name__ == "__main__":
    main()
