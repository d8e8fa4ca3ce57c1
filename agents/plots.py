"""The benchmark's figures: per-metric bars over scenarios, the paper scenario's
trajectories (the paper's Fig. 3 panels, one per method) and error norms; and evaluate's
Fig. 3 pair of one episode per method and scenario; the held-out robots' adaptation
figure (error norms, adaptive estimates against the true theta). matplotlib is imported here only; every
PNG is written atomically (baselines.figures.save)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from baselines.figures import save, trajectory_panel, write_episode

__all__ = ["METRIC_LABELS", "adaptation_figure", "benchmark_figures", "episode_figures"]

#: What each plotted metric is (y-axis labels): Table I's indexes, RMSE, and the effort.
METRIC_LABELS = {
    "IAE_P": "IAE_P = sum Ts ||e_P||",
    "IAE_S": "IAE_S = sum Ts ||e_S||",
    "ITAE_P": "ITAE_P = sum t Ts ||e_P||",
    "ITAE_S": "ITAE_S = sum t Ts ||e_S||",
    "RMSE_P": "RMSE_P = sqrt(mean ||e_P||^2)",
    "effort": "effort = sum Ts mean_i ||v_ref,i||^2\n[(m/s)^2 s + (rad/s)^2 s]",
}


def benchmark_figures(rows: list[dict], runs: dict, out: Path) -> list[Path]:
    """bar_<metric>.png for every metric of METRIC_LABELS; with ``runs`` (method -> the
    paper scenario's recorded episode, a baselines.reproduce.Run) trajectories_paper.png and
    errors_paper.png. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lookup = {(r["method"], r["scenario"]): r for r in rows}
    files = []
    width = 0.8 / len(methods)
    for m, label in METRIC_LABELS.items():
        fig, ax = plt.subplots(figsize=(10, 4))
        for i, meth in enumerate(methods):
            means = [lookup[(meth, s)][m]["mean"] for s in scenarios]
            cis = [lookup[(meth, s)][m]["ci95"] for s in scenarios]
            ax.bar(np.arange(len(scenarios)) + i * width, means, width, yerr=cis, capsize=2, label=meth)
        ax.set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2, scenarios)
        ax.set_ylabel(label, fontsize=8)
        ax.set_title(f"{m}: mean and 95 % interval over seeds (lower is better)", fontsize=10)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        ax.grid(axis="y", alpha=0.3)
        files.append(save(fig, out / f"bar_{m}.png", dpi=110))
    if not runs:
        return files
    cols = min(len(runs), 2)
    rows_ = -(-len(runs) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(6.2 * cols, 3.4 * rows_), squeeze=False)
    for ax, (meth, run) in zip(axes.flat, runs.items(), strict=False):  # spare axes are hidden
        trajectory_panel(ax, run, legend=False)
        ax.set_title(f"{meth}: IAE_P {run.metrics['IAE_P']:.2f}, IAE_S {run.metrics['IAE_S']:.2f}",
                     fontsize=9)
    for ax in list(axes.flat)[len(runs):]:
        ax.set_axis_off()
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle("paper scenario: desired formations shaded, actual ones dashed, every 6 s", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    files.append(save(fig, out / "trajectories_paper.png", dpi=110))
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    for meth, run in runs.items():
        axes[0].plot(run.t, np.linalg.norm(run.q_err[:, :3], axis=1), lw=1, label=meth)
        axes[1].plot(run.t, np.linalg.norm(run.q_err[:, 3:], axis=1), lw=1, label=meth)
    axes[0].set_ylabel("||e_P|| = ||(x, y, psi)_F error||", fontsize=8)
    axes[1].set_ylabel("||e_S|| = ||(p, q, beta)_F error||", fontsize=8)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("paper scenario: formation pose and shape error norms", fontsize=10)
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    for ax in axes:
        ax.grid(alpha=0.3)
    files.append(save(fig, out / "errors_paper.png", dpi=110))
    return files


def episode_figures(episodes: Mapping[tuple[str, str], Any], out: Path, seed: int) -> list[Path]:
    """The paper's Fig. 3 pair of each recorded episode (``{(method, scenario):
    baselines.reproduce.Run}``, formation 0 seeded ``seed``), drawn by the same code as
    ``formation-env reproduce`` (baselines.figures.write_episode):
    OUT/<method>_<scenario>_trajectory.png and OUT/<method>_<scenario>_errors.png."""
    files: list[Path] = []
    for (method, scenario), run in episodes.items():
        label = (f"by {method}, {scenario} scenario, seed {seed} (IAE_P {run.metrics['IAE_P']:.2f}, "
                 f"IAE_S {run.metrics['IAE_S']:.2f})")
        stem = Path(out) / f"{method}_{scenario}"
        files += write_episode(run, label, stem.with_name(stem.name + "_trajectory.png"),
                               stem.with_name(stem.name + "_errors.png"))
    return files


_THETA_LABELS = ("th1", "th2", "th3", "th4", "th5", "th6")


def adaptation_figure(runs: Mapping[str, Any], adaptive: str, learned: str, title: str, path: Path) -> Path:
    """One episode (``runs``: method -> baselines.reproduce.Run of the same seed): the
    pose and shape error norms of ``adaptive`` and ``learned``, and ``adaptive``'s
    estimates of eq. 8's six parameters per robot (solid) against the robots' true values
    (dashed). Written to ``path``; returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = runs[adaptive]
    if run.theta_hat is None or run.theta is None:
        raise ValueError(f"{adaptive}'s recorded run has no estimates (not a model-based compensator)")
    fig, ax = plt.subplot_mosaic([["P"] * 3, ["S"] * 3, list(_THETA_LABELS[:3]), list(_THETA_LABELS[3:])],
                                 figsize=(11, 10))
    for meth, style in ((adaptive, "-"), (learned, "--")):
        r = runs[meth]
        ax["P"].plot(r.t, np.linalg.norm(r.q_err[:, :3], axis=1), style, lw=1,
                     label=f"{meth} (IAE_P {r.metrics['IAE_P']:.2f})")
        ax["S"].plot(r.t, np.linalg.norm(r.q_err[:, 3:], axis=1), style, lw=1,
                     label=f"{meth} (IAE_S {r.metrics['IAE_S']:.2f})")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, name in enumerate(_THETA_LABELS):
        for i in range(run.theta.shape[1]):
            ax[name].plot(run.t, run.theta_hat[:, i, j], color=colors[i], lw=1,
                          label=f"robot {i + 1} estimate" if j == 0 else None)
            ax[name].plot(run.t, run.theta[:, i, j], "--", color=colors[i], lw=1,
                          label=f"robot {i + 1} true" if j == 0 else None)
        ax[name].set_title(f"{name} ({adaptive})", fontsize=9)
        ax[name].grid(alpha=0.3)
    ax["P"].set_ylabel("||e_P|| = ||(x, y, psi)_F error||", fontsize=8)
    ax["S"].set_ylabel("||e_S|| = ||(p, q, beta)_F error||", fontsize=8)
    for name in _THETA_LABELS[3:]:
        ax[name].set_xlabel("t [s]")
    ax["P"].set_title(title, fontsize=10)
    for key in ("P", "S"):
        ax[key].legend(fontsize=8, loc="upper right", frameon=False)
        ax[key].grid(alpha=0.3)
    ax["th1"].legend(fontsize=7, loc="best", frameon=False)
    fig.tight_layout()
    return save(fig, Path(path), dpi=110)
