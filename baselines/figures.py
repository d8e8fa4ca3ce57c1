"""Fig. 3 of the paper: trajectories with desired (shaded) and actual (dashed) triangles,
and the pose and shape errors over time. matplotlib is imported here only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formation_env.files import atomic_path

__all__ = ["error_panels", "save", "trajectory_panel", "write_episode", "write_fig3"]

_LABELS = {"none": "without dynamic compensation", "fixed": "with fixed dynamic compensation",
           "adaptive": "with adaptive dynamic compensation"}


def trajectory_panel(ax, run, every: float = 6.0, legend: bool = True) -> None:
    """Fig. 3 (a, c): the desired centroid path, the robots' paths, and every ``every``
    seconds the desired formation (shaded) and the actual one (dashed) of ``run`` (a
    :class:`baselines.reproduce.Run`)."""
    from formation_env import geometry

    r = run.q_des.shape[1] // 2  # R robots (3: the paper's triangle)
    x_des = geometry.inverse(run.q_des, check=False) if r == 3 else geometry.inverse_n(run.q_des, check=False)
    ax.plot(run.q_des[:, 0], run.q_des[:, 1], color="0.6", lw=1.0, label="desired centroid")
    for i in range(r):
        ax.plot(run.positions[:, 2 * i], run.positions[:, 2 * i + 1], color=f"C{i % 10}", lw=0.9,
                label=f"R{i + 1}")
    step = max(1, int(round(every / (run.t[1] - run.t[0]))))
    for k in range(0, len(run.t), step):
        d = x_des[k].reshape(r, 2)
        # the outline: the triangle R1 R2 R3, or the desired points' convex hull (R > 3),
        # the actual robots joined in the same order
        order = np.arange(3) if r == 3 else geometry.hull_order(d)
        ax.fill(d[order, 0], d[order, 1], color="0.75", alpha=0.6, lw=0)
        a = run.positions[k].reshape(r, 2)[np.r_[order, order[0]]]
        ax.plot(a[:, 0], a[:, 1], "k--", lw=0.8)
    ax.fill([], [], color="0.75", alpha=0.6, label="desired formation")
    ax.plot([], [], "k--", lw=0.8, label="actual formation")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if legend:  # outside the axes: the paths fill them
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


def error_panels(axes, run) -> None:
    """Fig. 3 (b, d): the pose and the shape errors of ``run`` over time, one panel each
    (R > 3 robots: the shape panel adds each follower's |d_k error|)."""
    names = [("x_F", "m"), ("y_F", "m"), ("psi_F", "rad"), ("p_F", "m"), ("q_F", "m"), ("beta_F", "rad")]
    for j, (n, unit) in enumerate(names):
        ax = axes[0] if j < 3 else axes[1]
        ax.plot(run.t, run.q_err[:, j], lw=1.0, label=f"{n} error [{unit}]")
    for k in range(4, run.q_err.shape[1] // 2 + 1):
        e = run.q_err[:, 2 * k - 2:2 * k]
        axes[1].plot(run.t, np.hypot(e[:, 0], e[:, 1]), lw=0.8, label=f"|d_{k} error| [m]")
    for ax, title in zip(axes, ("pose errors", "shape errors"), strict=True):
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, ncol=3, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("t [s]")


def save(fig, path: Path, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (never a truncated file) and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def write_episode(run, label: str, trajectory_png: Path, errors_png: Path,
                  letters: tuple[str, str] = ("", "")) -> list[Path]:
    """The two Fig. 3 figures of one episode (a :class:`baselines.reproduce.Run`): the
    trajectory with desired (shaded) and actual (dashed) triangles, and the pose and shape
    errors, titled with ``label``; ``letters`` prefix the titles as the paper's "(a)"."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for path in (trajectory_png, errors_png):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    lt, le = (f"({x}) " if x else "" for x in letters)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    trajectory_panel(ax, run)
    ax.set_title(f"{lt}Trajectory followed {label}", fontsize=10)
    paths = [save(fig, Path(trajectory_png))]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    error_panels(axes, run)
    fig.suptitle(f"{le}Formation errors {label}", fontsize=10)
    paths.append(save(fig, Path(errors_png)))
    return paths


def write_fig3(runs: dict, out: Path) -> list[Path]:
    """Write fig3a/c (trajectories) and fig3b/d (errors) for 'none' and 'adaptive', plus
    the same two panels for 'fixed' (not in the paper), as PNGs in ``out``."""
    out = Path(out)
    paths = []
    letters = {"none": ("a", "b"), "adaptive": ("c", "d"), "fixed": ("e", "f")}
    for method, (lt, le) in letters.items():
        if method in runs:
            paths += write_episode(runs[method], _LABELS[method], out / f"fig3{lt}_trajectory_{method}.png",
                                   out / f"fig3{le}_errors_{method}.png", (lt, le))
    return paths
