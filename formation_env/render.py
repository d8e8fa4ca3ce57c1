"""Frame renderer for one formation of three unicycles, used by the environments' render modes.

``FormationRenderer.draw`` returns an ``(height, width, 3)`` uint8 RGB frame ("rgb_array")
drawn off-screen with matplotlib's Agg canvas (no pyplot, works headless); ``show`` puts a
frame in a matplotlib window ("human"). One figure is built on the first ``draw`` and its
artists are updated in place afterwards.

What a frame shows (world axes: +x right, +y up, equal scale, 1 pixel = ``2 view / width`` m):

* the desired triangle R1 R2 R3, filled light grey (:data:`DESIRED_FILL`);
* the actual triangle, dashed (:data:`ACTUAL_EDGE`);
* each robot as an arrowhead at its point of interest pointing along its heading psi
  (counter-clockwise from +x, the unicycle convention of :mod:`formation_env.dynamics`; not
  the formation heading psiF of :mod:`formation_env.geometry`), in :data:`ROBOT_COLOURS`;
* each robot's trail (its last ``trail`` positions) as a thin line in the same colour;
* the time ``"t = 12.3 s"`` top left and the grid spacing bottom right.

The camera follows the desired centroid: it is always at the centre of the frame.

matplotlib is imported inside the class, so ``import formation_env.render`` stays light.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.validation import as_finite_array

__all__ = ["ACTUAL_EDGE", "DESIRED_EDGE", "DESIRED_FILL", "ROBOT_COLOURS", "FormationRenderer"]

#: Fill of the desired triangle (opaque, drawn above the grid).
DESIRED_FILL = "#d3d3d3"
#: Outline of the desired triangle.
DESIRED_EDGE = "#a8a8a8"
#: Dashed outline of the actual triangle.
ACTUAL_EDGE = "#303030"
#: Marker and trail colour of robots R1, R2, R3 (matplotlib tab:blue, tab:orange, tab:green).
ROBOT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c")

_DPI = 100.0
#: Arrowhead outline in units of its length: tip, back-left, notch, back-right (heading +x).
_ARROW = np.array([[0.6, 0.0], [-0.4, 0.45], [-0.15, 0.0], [-0.4, -0.45]])
#: Backends on which ``show`` does nothing (no window to draw in).
_NON_INTERACTIVE = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})


def _grid_step(span: float) -> float:
    """A 1-2-5 step [m] giving about 8 grid cells over ``span`` [m]."""
    raw = span / 8.0
    decade = 10.0 ** math.floor(math.log10(raw))
    for mult in (1.0, 2.0, 5.0, 10.0):
        if raw <= mult * decade * 1.5:
            return mult * decade
    return 10.0 * decade


def _format_metres(step: float) -> str:
    return f"{step:g} m" if step >= 0.01 else f"{step * 1000:g} mm"


class FormationRenderer:
    """Draws one formation of three unicycle robots into RGB frames.

    Args:
        width: frame width [px].
        height: frame height [px].
        trail: number of past positions kept per robot (0: no trails).
        view: half-width [m] of the window around the desired centroid (the camera follows
            it); the half-height is ``view * height / width`` so the scale is equal in x and y.

    Raises:
        ConfigError: (a ValueError) if a size is not a positive integer, ``trail`` is
            negative or ``view`` is not a positive finite number.
    """

    def __init__(self, width: int = 480, height: int = 480, trail: int = 200, view: float = 4.0) -> None:
        for name, value, low in (("width", width, 1), ("height", height, 1), ("trail", trail, 0)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        try:
            view_f = float(view)
        except (TypeError, ValueError):
            raise ConfigError(f"view must be a positive number [m], got {view!r}") from None
        if not (math.isfinite(view_f) and view_f > 0.0):
            raise ConfigError(f"view must be a positive finite number [m], got {view!r}")
        self.width = int(width)
        self.height = int(height)
        self.trail = int(trail)
        self.view = view_f
        self._half_h = view_f * self.height / self.width
        self._grid = _grid_step(2.0 * max(view_f, self._half_h))
        self._arrow_len = view_f / 12.0  # [m]: width / 24 px (20 px at 480), whatever the view
        # Trails: the oldest-first positions of the last `trail` draws, (trail, 3, 2) [m].
        self._trail_buf = np.empty((self.trail, 3, 2))
        self._trail_n = 0
        self._fig: Any = None
        self._window: Any = None  # (pyplot figure, AxesImage) of show()
        self._show_disabled = False

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Clear the trails (call at every episode reset)."""
        self._trail_n = 0

    def draw(self, pose: np.ndarray, desired: np.ndarray, t: float) -> np.ndarray:
        """Append the robots' positions to the trails and render a frame.

        Args:
            pose: (3, 3) actual ``[x, y, psi]`` of each robot's point of interest
                [m, m, rad]; psi counter-clockwise from +x.
            desired: (6,) desired robot positions ``[x1 y1 x2 y2 x3 y3]`` [m].
            t: simulation time [s], printed as ``"t = 12.3 s"``.

        Returns:
            (height, width, 3) uint8 RGB frame (a new array, not a view of the canvas).

        Raises:
            InputError: (a ValueError) naming the argument if it has the wrong shape or
                holds NaN or inf.
        """
        pose = as_finite_array(pose, "pose")
        if pose.shape != (3, 3):
            raise InputError(f"pose must have shape (3, 3) [x, y, psi] per robot, got {pose.shape}")
        desired = as_finite_array(desired, "desired")
        if desired.shape != (6,):
            raise InputError(f"desired must have shape (6,) [x1 y1 x2 y2 x3 y3], got {desired.shape}")
        try:
            t_f = float(t)
        except (TypeError, ValueError):
            raise InputError(f"t must be a number [s], got {type(t).__name__}") from None
        if not math.isfinite(t_f):
            raise InputError(f"t must be finite, got {t!r}")

        if self._fig is None:
            self._build()
        self._push_trail(pose[:, :2])

        xy_d = desired.reshape(3, 2)
        cx, cy = xy_d.mean(axis=0)
        ax = self._ax
        ax.set_xlim(cx - self.view, cx + self.view)
        ax.set_ylim(cy - self._half_h, cy + self._half_h)
        self._grid_lines.set_segments(self._grid_segments(cx, cy))
        self._desired_patch.set_xy(xy_d)
        closed = pose[[0, 1, 2, 0], :2]
        self._actual_line.set_data(closed[:, 0], closed[:, 1])
        cos, sin = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        for i in range(3):
            rot = np.array([[cos[i], -sin[i]], [sin[i], cos[i]]])
            self._markers[i].set_xy(pose[i, :2] + self._arrow_len * _ARROW @ rot.T)
            pts = self._trail_buf[: self._trail_n, i]
            self._trails[i].set_data(pts[:, 0], pts[:, 1])
        self._time_text.set_text(f"t = {t_f:.1f} s")

        self._canvas.draw()
        rgba = np.asarray(self._canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[:, :, :3])

    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` in a matplotlib window ("human" render mode).

        Uses pyplot (interactive mode, ``imshow`` once then ``set_data``, ``pause(1e-3)``).
        A no-op on a non-interactive backend (Agg, e.g. on a headless machine); if pyplot
        cannot start its backend, warns once and becomes a no-op.

        Args:
            frame: (H, W, 3) uint8 RGB frame, e.g. from :meth:`draw`.
        """
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise InputError(f"frame must be an (H, W, 3) uint8 array, got {frame.shape} {frame.dtype}")
        if self._show_disabled:
            return
        try:
            import matplotlib
            import matplotlib.pyplot as plt

            backend = matplotlib.get_backend().lower()
        except (ImportError, RuntimeError) as exc:  # e.g. a GUI backend forced with no display
            warnings.warn(f"FormationRenderer.show disabled: {exc}", RuntimeWarning, stacklevel=2)
            self._show_disabled = True
            return
        if backend in _NON_INTERACTIVE or backend.startswith("module://matplotlib_inline"):
            return
        plt.ion()
        if self._window is None or not plt.fignum_exists(self._window[0].number):
            fig = plt.figure("formation-env", figsize=(frame.shape[1] / _DPI, frame.shape[0] / _DPI))
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame, interpolation="nearest"))
        else:
            self._window[1].set_data(frame)
        plt.pause(1e-3)

    def close(self) -> None:
        """Close the window of :meth:`show` and release the figure (a later ``draw`` rebuilds it)."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
        self._fig = None
        self._canvas = None

    # ------------------------------------------------------------------ internals
    def _push_trail(self, xy: np.ndarray) -> None:
        if self.trail == 0:
            return
        if self._trail_n == self.trail:
            self._trail_buf[:-1] = self._trail_buf[1:]
            self._trail_n -= 1
        self._trail_buf[self._trail_n] = xy
        self._trail_n += 1

    def _grid_segments(self, cx: float, cy: float) -> np.ndarray:
        """(n, 2, 2) grid lines [m] at multiples of the grid step covering the window."""
        g, vx, vy = self._grid, self.view, self._half_h
        xs = np.arange(math.ceil((cx - vx) / g), math.floor((cx + vx) / g) + 1) * g
        ys = np.arange(math.ceil((cy - vy) / g), math.floor((cy + vy) / g) + 1) * g
        seg = np.empty((xs.size + ys.size, 2, 2))
        seg[: xs.size, :, 0] = xs[:, None]
        seg[: xs.size, :, 1] = (cy - vy, cy + vy)
        seg[xs.size :, :, 0] = (cx - vx, cx + vx)
        seg[xs.size :, :, 1] = ys[:, None]
        return seg

    def _build(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Polygon

        # +1e-4 px: matplotlib < 3.9 truncates the pixel size, and w / dpi * dpi can be w - eps.
        fig = Figure(figsize=((self.width + 1e-4) / _DPI, (self.height + 1e-4) / _DPI), dpi=_DPI,
                     facecolor="white")
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        # No axis artists: ticks and their labels cost more than everything else together,
        # so the grid is a LineCollection recomputed from the limits in draw().
        ax.set_axis_off()
        ax.set_aspect("auto")  # the limits already have the frame's aspect ratio
        ax.set_autoscale_on(False)
        self._grid_lines = LineCollection([], colors="#ececec", linewidths=0.8, zorder=0)
        ax.add_collection(self._grid_lines, autolim=False)

        self._desired_patch = Polygon(np.zeros((3, 2)), closed=True, facecolor=DESIRED_FILL,
                                      edgecolor=DESIRED_EDGE, linewidth=1.0, zorder=1)
        ax.add_patch(self._desired_patch)
        self._trails = []
        self._markers = []
        for colour in ROBOT_COLOURS:
            line = Line2D([], [], color=colour, linewidth=1.0, zorder=2, solid_capstyle="round")
            ax.add_line(line)
            self._trails.append(line)
        self._actual_line = Line2D([], [], color=ACTUAL_EDGE, linewidth=1.5, linestyle=(0, (5, 3)),
                                   zorder=3)
        ax.add_line(self._actual_line)
        for colour in ROBOT_COLOURS:
            marker = Polygon(np.zeros((4, 2)), closed=True, facecolor=colour, edgecolor="black",
                             linewidth=0.8, zorder=4)
            ax.add_patch(marker)
            self._markers.append(marker)
        text_kw = {"transform": ax.transAxes, "fontsize": 11, "zorder": 5}
        self._time_text = ax.text(0.02, 0.98, "", ha="left", va="top", family="monospace", **text_kw)
        ax.text(0.98, 0.02, f"grid {_format_metres(self._grid)}", ha="right", va="bottom",
                color="#808080", **{**text_kw, "fontsize": 9})
        self._fig, self._canvas, self._ax = fig, canvas, ax
