"""Reproduction of the paper's Section V: the three simulations, Table I and Fig. 3.

    formation-env reproduce [--json FILE] [--out DIR] [--sweep] [--tune]

The three runs share robots, initial poses, trajectory and kappa; they differ only in the
compensation layer: none; eq. 9 from 40 % wrong estimates; eqs. 9-10 from the same
estimates. All configuration lives in :class:`baselines.paper_config.PaperSettings`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.metrics import performance_indexes
from baselines.paper_config import PAPER_TABLE_I, PaperSettings
from formation_env import geometry
from formation_env.compensation import COMPENSATORS, Compensator, CompensatorGains
from formation_env.compensation import make_compensator as compensator_by_name
from formation_env.control.multilayer import MultiLayerController
from formation_env.files import atomic_write_text, strict_json
from formation_env.planning import FormationPlan, paper_plan
from formation_env.planning.cluster import ClusterPlan
from formation_env.robot.params import ActuatorLimits, RobotParams
from formation_env.sim.simulator import BatchSimulator

__all__ = ["METHODS", "Run", "initial_pose", "paper_compensator", "run_paper", "simulate", "table"]

#: the paper's three simulations, one per compensation layer (the registry's names, its order)
METHODS = COMPENSATORS.names


@dataclass
class Run:
    """Time series of one simulation (N = 1 formation)."""

    method: str
    t: np.ndarray  # (K,) [s], time at which q was measured
    q: np.ndarray  # (K, 6)
    q_des: np.ndarray  # (K, 6)
    q_err: np.ndarray  # (K, 6), psi wrapped
    positions: np.ndarray  # (K, 6) robot points of interest [m]
    v: np.ndarray  # (K, 3, 2) robot velocities
    v_ref: np.ndarray  # (K, 3, 2)
    theta_hat: np.ndarray | None  # (K, 3, 6) estimates for model-based compensators
    metrics: dict[str, float]
    theta: np.ndarray | None = None  # (K, 3, 6) the robots' true parameters, where recorded


def robot_params(s: PaperSettings, num_robots: int = 3) -> RobotParams:
    limits = ActuatorLimits() if s.actuator_limits else ActuatorLimits.none()
    return RobotParams.from_presets(s.robot, a=s.a, limits=limits, num_robots=num_robots)


def paper_plan_for(s: PaperSettings,
                   shape: np.ndarray | ClusterPlan | None = None) -> FormationPlan | ClusterPlan:
    """The paper's plan (shape None), its path with the R-robot ``shape`` (q[3:], e.g.
    :func:`formation_env.geometry.regular_polygon`) held, or a ClusterPlan as given."""
    if isinstance(shape, ClusterPlan):
        return shape
    plan = paper_plan(1, s.shape_transition)
    return plan if shape is None else ClusterPlan.constant(plan, shape)


def initial_pose(s: PaperSettings, shape: np.ndarray | ClusterPlan | None = None) -> np.ndarray:
    """(R, 3) initial [x, y, psi]: the desired formation at t = 0 moved by initial_offset
    (R = 3 and the paper's plan for shape None)."""
    q0 = paper_plan_for(s, shape)(np.zeros(1))[0][0].copy()
    dx, dy, dpsi = s.initial_offset
    q0[:3] += (dx, dy, dpsi)
    r = q0.size // 2
    x0 = (geometry.inverse(q0) if r == 3 else geometry.inverse_n(q0)).reshape(r, 2)
    return np.column_stack([x0, np.zeros(r)])  # heading 0: along the path's initial +x


def paper_compensator(method: str, s: PaperSettings, theta: np.ndarray) -> Compensator:
    """The compensation layer ``method`` with the paper's settings ``s``: estimates
    (1 + estimate_error) theta, its T(v_err) gains and (adaptive) its gamma, Gamma."""
    options = {"gamma": s.gamma, "Gamma": tuple(s.Gamma)} if method == "adaptive" else {}
    return compensator_by_name(method, (1.0 + s.estimate_error) * theta,
                               CompensatorGains(s.k_u, s.k_w, s.l_u, s.l_w), **options)


def make_compensator(method: str, s: PaperSettings, theta: np.ndarray) -> Compensator:
    """Deprecated name of :func:`paper_compensator` (0.1; two functions of this name had
    different signatures: formation_env.compensation.make_compensator is the registry's)."""
    warnings.warn("baselines.reproduce.make_compensator is now paper_compensator", DeprecationWarning,
                  stacklevel=2)
    return paper_compensator(method, s, theta)


def simulate(method: str, s: PaperSettings, shape: np.ndarray | ClusterPlan | None = None) -> Run:
    """One of the paper's three simulations; with ``shape`` (q[3:] of R >= 3 robots, e.g.
    :func:`formation_env.geometry.regular_polygon`) the same for R robots of the paper's
    preset on the paper's path, that shape held, or on a ClusterPlan's (issue 15: the scheme
    for n robots). Run's arrays then have 2R entries for q and R robots."""
    plan = paper_plan_for(s, shape)
    robot = robot_params(s, 3 if shape is None else plan.num_robots)
    sim = BatchSimulator(1, robot, dt=s.dt, substeps=s.substeps)
    sim.reset(initial_pose(s, shape), seed=0)
    ctrl = MultiLayerController.for_robot(plan, s.kappa,
                                          paper_compensator(method, s, robot.theta), robot, s.dt,
                                          s.clip_vd_dot)
    ctrl.reset(1)
    steps = int(round(s.duration / s.dt))
    rec: dict[str, list] = {k: [] for k in ("t", "q", "q_des", "q_err", "x", "v", "v_ref", "th")}
    for _ in range(steps + 1):
        pose, vel = sim.measure()
        v_ref = ctrl(sim.t, pose, vel)
        sig = ctrl.last
        rec["t"].append(sim.t[0])
        rec["q"].append(sig.q[0])
        rec["q_des"].append(sig.q_des[0])
        rec["q_err"].append(sig.q_err[0])
        rec["x"].append(sim.positions[0])
        rec["v"].append(vel[0])
        rec["v_ref"].append(v_ref[0])
        th = ctrl.compensator.theta_hat
        rec["th"].append(None if th is None else th[0])
        sim.step(v_ref)
        if sim.diverged[0]:
            raise FloatingPointError(
                f"{method}: the closed loop diverged at t = {sim.t[0]:.1f} s (state overflow); "
                "an unstable setting, e.g. a high kappa without actuator limits")
    arr = {k: np.array(v) for k, v in rec.items() if k != "th"}
    theta_hat = None if rec["th"][0] is None else np.array(rec["th"])
    metrics = performance_indexes(arr["t"], arr["q_err"], s.dt, s.metric)
    return Run(method, arr["t"], arr["q"], arr["q_des"], arr["q_err"], arr["x"], arr["v"],
               arr["v_ref"], theta_hat, metrics)


def run_paper(s: PaperSettings | None = None) -> dict[str, Run]:
    """The three simulations of Section V."""
    s = s or PaperSettings()
    return {m: simulate(m, s) for m in METHODS}


def table(runs: dict[str, Run]) -> str:
    """Table I side by side with the paper's values, plus the none/adaptive ratios."""
    keys = ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S")
    lines = ["| method | " + " | ".join(f"{k} (ours / paper)" for k in keys) + " |",
             "|---|" + "---|" * len(keys)]
    for m, run in runs.items():
        cells = [f"{run.metrics[k]:.2f} / {PAPER_TABLE_I[m][k]:.1f}" for k in keys]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    for a, b in (("none", "adaptive"), ("none", "fixed"), ("fixed", "adaptive")):
        ours = [runs[a].metrics[k] / runs[b].metrics[k] for k in keys]
        paper = [PAPER_TABLE_I[a][k] / PAPER_TABLE_I[b][k] for k in keys]
        cells = [f"{o:.2f} / {p:.2f}" for o, p in zip(ours, paper, strict=True)]
        lines.append(f"| ratio {a}/{b} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ordering_holds(metrics: dict[str, dict[str, float]]) -> bool:
    """The paper's result: fixed < none and adaptive < fixed on all four indexes."""
    return all(metrics["adaptive"][k] < metrics["fixed"][k] < metrics["none"][k]
               for k in ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S"))


def sweep(s: PaperSettings, kappas=(0.4, 0.8, 1.2), errors=(-0.4, 0.0, 0.4),
          robots=("pioneer3dx_laser", "pioneer3dx", "robulab10")) -> list[dict]:
    """Sensitivity of Table I to kappa (all six gains), the initial estimate error and the robot."""
    rows = []
    for robot in robots:
        for k in kappas:
            for e in errors:
                si = dataclasses.replace(s, robot=robot, kappa=(k,) * 6, estimate_error=e)
                met = {m: simulate(m, si).metrics for m in METHODS}
                rows.append({"robot": robot, "kappa": k, "estimate_error": e, **met,
                             "ordering_holds": ordering_holds(met),
                             "fixed_beats_none": all(met["fixed"][i] < met["none"][i] for i in met["none"]),
                             "adaptive_beats_fixed": all(met["adaptive"][i] < met["fixed"][i]
                                                         for i in met["none"])})
    return rows


KAPPA_GRID = tuple(round(0.1 * i, 1) for i in range(1, 31))


def tune_kappa(s: PaperSettings, grid: tuple[float, ...] = KAPPA_GRID) -> list[tuple]:
    """The paper's tuning: compensation off, kappa (all six) minimising IAE_P + IAE_S."""
    out = []
    for k in grid:
        m = simulate("none", dataclasses.replace(s, kappa=(float(k),) * 6)).metrics
        out.append((float(k), m["IAE_P"] + m["IAE_S"], m))
    return out


def to_json(runs: dict[str, Run], s: PaperSettings, sweep_rows: list | None = None) -> dict:
    out = {m: runs[m].metrics for m in METHODS}
    out["paper"] = PAPER_TABLE_I
    out["settings"] = s.as_dict()
    if sweep_rows is not None:
        out["sweep"] = sweep_rows
    return out


def main(argv: list[str] | None = None) -> int:
    from formation_env.cli import check_output_dir, check_output_file, command_parser

    p = command_parser("formation-env reproduce", __doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("out/reproduce"), help="directory for the PNGs")
    p.add_argument("--json", type=Path, default=None, help="write Table I, paper values, settings")
    p.add_argument("--sweep", action="store_true", help="sensitivity to kappa and estimate error")
    p.add_argument("--tune", action="store_true", help="re-run the kappa tuning (compensation off)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    args = p.parse_args(argv)
    if not args.no_figures:  # the outputs are checked before the simulations run
        check_output_dir(args.out, "--out")
    if args.json:
        check_output_file(args.json, "--json")
    s = PaperSettings()
    runs = run_paper(s)
    print("Table I (IAE = sum Ts ||e||, ITAE = sum t Ts ||e||; P = (xF, yF, psiF), S = (pF, qF, betaF))")
    print(table(runs))
    print("paper ordering (adaptive < fixed < none on all four):",
          ordering_holds({m: r.metrics for m, r in runs.items()}))
    rows = None
    if args.tune:
        res = tune_kappa(s)
        best = min(res, key=lambda r: r[1])
        print("kappa tuning, compensation off: kappa -> IAE_P + IAE_S")
        print("  " + ", ".join(f"{k:.1f}: {v:.2f}" for k, v, _ in res))
        print(f"  best kappa = {best[0]} (configured: {s.kappa[0]})")
    if args.sweep:
        rows = sweep(s)
        print("sweep: robot, kappa, estimate error -> IAE_P none/fixed/adaptive; orderings")
        for r in rows:
            iae = "/".join(f"{r[m]['IAE_P']:.2f}" for m in METHODS)
            print(f"  {r['robot']:<17} kappa {r['kappa']:.1f}  error {r['estimate_error']:+.1f}  "
                  f"IAE_P {iae:<20} paper ordering {'yes' if r['ordering_holds'] else 'no '}  "
                  f"fixed<none {'yes' if r['fixed_beats_none'] else 'no '}  "
                  f"adaptive<fixed {'yes' if r['adaptive_beats_fixed'] else 'no'}")
        print(f"  paper ordering holds in {sum(r['ordering_holds'] for r in rows)}/{len(rows)} settings")
    text = strict_json(to_json(runs, s, rows)) if args.json else None  # fails before any write
    if not args.no_figures:
        from baselines.figures import write_fig3

        paths = write_fig3(runs, args.out)
        print("figures:", ", ".join(str(p) for p in paths))
    if text is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.json, text)
        print("json:", args.json)
    return 0
