"""Frame renderer for one formation of three unicycles, used by the environments' render modes.

``FormationRenderer.draw`` returns an ``(height, width, 3)`` uint8 RGB frame ("rgb_array")
drawn off-screen with matplotlib's Agg canvas (no pyplot, works headless); ``show`` puts a
frame in a matplotlib window ("human"). One figure is built on the first ``draw`` and its
artists are updated in place afterwards.

What a frame shows (world axes: +x right, +y up, equal scale in x and y), after the paper's
Fig. 3:

* the desired triangle R1 R2 R3, filled light grey (:data:`DESIRED_FILL`; ``show_desired``);
* the actual triangle, dashed (:data:`ACTUAL_EDGE`);
* the desired centroid path of the whole episode (:data:`PATH_COLOUR`; ``show_path``), given
  to :meth:`FormationRenderer.reset`;
* the actual centroid's trail since the reset (:data:`CENTROID_COLOUR`);
* each robot as an arrowhead at its point of interest pointing along its heading psi
  (counter-clockwise from +x, the unicycle convention of :mod:`formation_env.robot.dynamics`; not
  the formation heading psiF of :mod:`formation_env.geometry`), in :data:`ROBOT_COLOURS`,
  with its trail (its last ``trail`` positions) as a thin line in the same colour;
* obstacles (:class:`formation_env.obstacles.Obstacles`, given to :meth:`FormationRenderer.reset`):
  circles filled and walls as thick lines in :data:`OBSTACLE_COLOUR`;
* where an on-line planner changes the references (``reactive``): the references' centroid
  since the reset, dotted (:data:`REFERENCE_COLOUR`), beside the off-line desired path;
* the time ``"t = 12.3 s"`` top left, the grid spacing bottom right and a legend bottom left
  (``show_legend``).

Cameras (``view``): ``"follow"`` centres every frame on the actual formation centroid (the
mean of the three positions) with a window ``follow_width`` metres wide; ``"path"`` is fixed
from the first frame after each reset to the episode's end: it frames the bounding box of
the desired path, the points given to ``reset`` and the first frame's robots, plus margins.
Either way the frame size is fixed (``width`` x ``height``), as video recorders need.

matplotlib is imported inside the class, so ``import formation_env.envs.render`` stays light.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from formation_env import geometry
from formation_env.errors import ConfigError, InputError
from formation_env.validation import as_finite_array

__all__ = ["ACTUAL_EDGE", "CENTROID_COLOUR", "DESIRED_EDGE", "DESIRED_FILL", "OBSTACLE_COLOUR",
           "FOLLOWER_COLOUR", "PATH_COLOUR", "REFERENCE_COLOUR", "ROBOT_COLOURS", "VIEWS",
           "FormationRenderer"]

#: Fill of the desired triangle (opaque, drawn above the grid and the desired path).
DESIRED_FILL = "#d3d3d3"
#: Outline of the desired triangle.
DESIRED_EDGE = "#a8a8a8"
#: Dashed outline of the actual triangle.
ACTUAL_EDGE = "#303030"
#: Marker and trail colour of robots R1, R2, R3 (matplotlib tab:blue, tab:orange, tab:green).
ROBOT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c")
#: Marker and trail colour of the followers R4 ... (num_robots > 3; tab:grey).
FOLLOWER_COLOUR = "#7f7f7f"
#: The desired centroid path, a wide pale band under the thin centroid trail so that both
#: show where the formation tracks well (light tab:purple, apart from the robots' colours).
PATH_COLOUR = "#c5b0d5"
#: The actual centroid's trail.
CENTROID_COLOUR = "#000000"
#: Obstacles (filled circles, wall segments).
OBSTACLE_COLOUR = "#8c564b"
#: The changed references' centroid (dotted): where the on-line planner sent the formation.
REFERENCE_COLOUR = "#9467bd"
#: Camera modes (``view``).
VIEWS = ("follow", "path")

_DPI = 100.0
#: Arrowhead outline in units of its length: tip, back-left, notch, back-right (heading +x).
_ARROW = np.array([[0.6, 0.0], [-0.4, 0.45], [-0.15, 0.0], [-0.4, -0.45]])
#: Arrowhead length: 0.35 m (about half a Pioneer) kept between 8 px and width / 24 px.
_ARROW_M, _ARROW_MIN_PX = 0.35, 8.0
#: Path view: margin around the framed points [m] and as a fraction of their extent, and
#: the smallest half-width [m] (a path that stays put still gets a sensible window).
_PATH_MARGIN_M, _PATH_MARGIN_FRAC, _PATH_MIN_HALF = 0.5, 0.05, 1.0
#: Positions kept in the centroid trail (20000 steps = 33 min at Ts = 0.1 s).
_CENTROID_TRAIL_MAX = 20_000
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


def _points(value: object, name: str) -> np.ndarray:
    """(K, 2) finite float points [m] (K may be 0), or InputError naming ``name``."""
    arr = as_finite_array(value, name)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(f"{name} must have shape (K, 2) [x, y] points, got {arr.shape}")
    return arr


class FormationRenderer:
    """Draws one formation of three unicycle robots into RGB frames.

    Args:
        width: frame width [px].
        height: frame height [px].
        trail: number of past positions kept per robot (0: no robot trails; the centroid
            trail always covers the episode).
        view: camera, ``"follow"`` (centred on the actual formation centroid) or ``"path"``
            (fixed per episode, framing the desired path; see the module docstring).
        follow_width: width [m] of the window of the follow view; its height is
            ``follow_width * height / width`` (equal scale in x and y).
        show_path: draw the desired centroid path given to :meth:`reset`.
        show_desired: draw the desired formation triangle.
        show_legend: draw the legend.

    Raises:
        ConfigError: (a ValueError) naming the argument if a size is not a positive
            integer, ``trail`` is negative, ``view`` is not one of :data:`VIEWS`,
            ``follow_width`` is not a positive finite number or a ``show_*`` is not a bool.
    """

    def __init__(self, width: int = 480, height: int = 480, trail: int = 200, view: str = "follow",
                 follow_width: float = 8.0, show_path: bool = True, show_desired: bool = True,
                 show_legend: bool = True, num_robots: int = 3) -> None:
        for name, value, low in (("width", width, 1), ("height", height, 1), ("trail", trail, 0),
                                 ("num_robots", num_robots, 3)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if not isinstance(view, str) or view not in VIEWS:
            raise ConfigError(f"view must be one of {list(VIEWS)}, got {view!r}")
        try:
            fw = float(follow_width)
        except (TypeError, ValueError):
            raise ConfigError(f"follow_width must be a positive number [m], got {follow_width!r}") from None
        if isinstance(follow_width, bool) or not (math.isfinite(fw) and fw > 0.0):
            raise ConfigError(f"follow_width must be a positive finite number [m], got {follow_width!r}")
        for name, value in (("show_path", show_path), ("show_desired", show_desired),
                            ("show_legend", show_legend)):
            if not isinstance(value, (bool, np.bool_)):
                raise ConfigError(f"{name} must be True or False, got {value!r}")
        self.width = int(width)
        self.height = int(height)
        self.trail = int(trail)
        self.view = view
        self.follow_width = fw
        self.show_path = bool(show_path)
        self.show_desired = bool(show_desired)
        self.show_legend = bool(show_legend)
        self.num_robots = int(num_robots)
        # Trails: the oldest-first positions of the last `trail` draws, (trail, R, 2) [m].
        self._trail_buf = np.empty((self.trail, self.num_robots, 2))
        self._trail_n = 0
        # The centroid trail grows (doubling) up to _CENTROID_TRAIL_MAX positions.
        self._centroid_buf = np.empty((64, 2))
        self._centroid_n = 0
        self._path = np.empty((0, 2))
        self._bounds = np.empty((0, 2))
        self._obstacles: Any = None
        self._reference: list[np.ndarray] = []  # the changed references' centroid since the reset
        self._camera: tuple[float, float, float] | None = None  # path view: (cx, cy, half_w)
        self._fig: Any = None
        self._window: Any = None  # (pyplot figure, AxesImage) of show()
        self._show_disabled = False

    # ------------------------------------------------------------------ public API
    @property
    def camera(self) -> tuple[float, float, float, float] | None:
        """The last frame's window ``(x_min, x_max, y_min, y_max)`` [m] (None before a draw)."""
        return self._limits if self._fig is not None else None

    def reset(self, path: np.ndarray | None = None, bounds: np.ndarray | None = None,
              obstacles: Any = None) -> None:
        """Start an episode: clear the trails, set the desired path and the obstacles and
        (path view) re-frame.

        Args:
            path: (M, 2) desired centroid positions [m] over the episode, drawn as a line
                (None: no path).
            bounds: (K, 2) further points [m] the path view must frame, e.g. the desired
                robot positions along the path (None: none). The path view also frames
                ``path`` and the first drawn frame's robots and desired positions.
            obstacles: the episode's :class:`formation_env.obstacles.Obstacles` (None: none).

        Raises:
            InputError: (a ValueError) naming the argument if it is not (K, 2) or not finite.
        """
        new_path = np.empty((0, 2)) if path is None else _points(path, "path")
        new_bounds = np.empty((0, 2)) if bounds is None else _points(bounds, "bounds")
        if obstacles is not None and not hasattr(obstacles, "circles"):
            raise InputError(f"obstacles must be an Obstacles or None, got {type(obstacles).__name__}")
        self._path, self._bounds = new_path, new_bounds
        self._obstacles = obstacles
        self._trail_n = 0
        self._centroid_n = 0
        self._reference = []
        self._camera = None
        if self._fig is not None:
            self._reference_line.set_data([], [])
            self._path_line.set_data(self._path[:, 0], self._path[:, 1])
            self._draw_obstacles()

    def draw(self, pose: np.ndarray, desired: np.ndarray, t: float,
             reference: np.ndarray | None = None) -> np.ndarray:
        """Append the robots' and centroid's positions to the trails and render a frame.

        Args:
            pose: (R, 3) actual ``[x, y, psi]`` of each robot's point of interest
                [m, m, rad]; psi counter-clockwise from +x (R = num_robots).
            desired: (2R,) desired robot positions ``[x1 y1 x2 y2 ...]`` [m]. The
                formations are outlined as the triangle R1 R2 R3 (R = 3) or the desired
                points' convex hull, the actual robots joined in the same order.
            t: simulation time [s], printed as ``"t = 12.3 s"``.
            reference: (2,) the references' centroid [m] when an on-line planner changed
                them (appended to its dotted trail; None: nothing appended).

        Returns:
            (height, width, 3) uint8 RGB frame (a new array, not a view of the canvas).

        Raises:
            InputError: (a ValueError) naming the argument if it has the wrong shape or
                holds NaN or inf.
        """
        r = self.num_robots
        pose = as_finite_array(pose, "pose")
        if pose.shape != (r, 3):
            raise InputError(f"pose must have shape ({r}, 3) [x, y, psi] per robot, got {pose.shape}")
        desired = as_finite_array(desired, "desired")
        if desired.shape != (2 * r,):
            raise InputError(f"desired must have shape ({2 * r},) [x1 y1 x2 y2 ...], got {desired.shape}")
        try:
            t_f = float(t)
        except (TypeError, ValueError):
            raise InputError(f"t must be a number [s], got {type(t).__name__}") from None
        if not math.isfinite(t_f):
            raise InputError(f"t must be finite, got {t!r}")

        if reference is not None:
            reference = as_finite_array(reference, "reference")
            if reference.shape != (2,):
                raise InputError(f"reference must have shape (2,) [x, y], got {reference.shape}")
        if self._fig is None:
            self._build()
            self._draw_obstacles()
        self._push_trail(pose[:, :2])
        if reference is not None:
            self._reference.append(reference)
            ref = np.array(self._reference)
            self._reference_line.set_data(ref[:, 0], ref[:, 1])
        xy_d = desired.reshape(r, 2)
        if self.view == "follow":
            cx, cy = pose[:, :2].mean(axis=0)
            self._set_camera(cx, cy, 0.5 * self.follow_width)
        else:
            if self._camera is None:
                self._camera = self._frame_path(pose[:, :2], xy_d)
            self._set_camera(*self._camera)

        order = [0, 1, 2] if r == 3 else geometry.hull_order(xy_d).tolist()
        if self.show_desired:
            self._desired_patch.set_xy(xy_d[order])
        closed = pose[[*order, order[0]], :2]
        self._actual_line.set_data(closed[:, 0], closed[:, 1])
        cos, sin = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        for i in range(r):
            rot = np.array([[cos[i], -sin[i]], [sin[i], cos[i]]])
            self._markers[i].set_xy(pose[i, :2] + self._arrow_len * _ARROW @ rot.T)
            pts = self._trail_buf[: self._trail_n, i]
            self._trails[i].set_data(pts[:, 0], pts[:, 1])
        c = self._centroid_buf[: self._centroid_n]
        self._centroid_line.set_data(c[:, 0], c[:, 1])
        self._time_text.set_text(f"t = {t_f:.1f} s")

        self._canvas.draw()
        rgba = np.asarray(self._canvas.buffer_rgba())
        frame = np.ascontiguousarray(rgba[:, :, :3])
        if self._legend is not None:  # "over" compositing of the pre-drawn legend
            rows, cols, premultiplied, transparency = self._legend
            region = frame[rows, cols]
            frame[rows, cols] = (premultiplied + region * transparency + 0.5).astype(np.uint8)
        return frame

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
        if self.trail:
            if self._trail_n == self.trail:
                self._trail_buf[:-1] = self._trail_buf[1:]
                self._trail_n -= 1
            self._trail_buf[self._trail_n] = xy
            self._trail_n += 1
        buf = self._centroid_buf
        if self._centroid_n == buf.shape[0]:
            if buf.shape[0] < _CENTROID_TRAIL_MAX:  # amortised O(1) appends
                self._centroid_buf = buf = np.concatenate(
                    [buf, np.empty((min(buf.shape[0], _CENTROID_TRAIL_MAX - buf.shape[0]), 2))])
            else:  # full: drop the oldest position
                buf[:-1] = buf[1:]
                self._centroid_n -= 1
        buf[self._centroid_n] = xy.mean(axis=0)
        self._centroid_n += 1

    def _frame_path(self, pose_xy: np.ndarray, desired_xy: np.ndarray) -> tuple[float, float, float]:
        """Path view camera (centre x, centre y, half-width) [m]: the bounding box of the path,
        the bounds and the first frame's robots, plus margins, widened to the frame's aspect;
        if the legend would hide some of it, zoomed out and moved into the band above it."""
        pts = np.concatenate([self._path, self._bounds, pose_xy, desired_xy])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        margin = _PATH_MARGIN_M + _PATH_MARGIN_FRAC * float(np.max(hi - lo))
        hx, hy = 0.5 * (hi - lo) + margin
        cx, cy = 0.5 * (lo + hi)
        aspect = self.width / self.height
        half_w = max(hx, hy * aspect, _PATH_MIN_HALF)
        if self._legend is not None:
            rows, cols = self._legend[:2]
            m_per_px = 2.0 * half_w / self.width
            col = (pts[:, 0] - (cx - half_w)) / m_per_px
            row = (cy + half_w / aspect - pts[:, 1]) / m_per_px
            if np.any((col < cols.stop) & (row >= rows.start)):
                band = max(0.5, rows.start / self.height - 0.01)  # height share above the legend
                half_w = max(hx, hy / band * aspect, _PATH_MIN_HALF)
                cy -= (1.0 - band) * half_w / aspect
        return float(cx), float(cy), half_w

    def _set_camera(self, cx: float, cy: float, half_w: float) -> None:
        half_h = half_w * self.height / self.width
        limits = (cx - half_w, cx + half_w, cy - half_h, cy + half_h)
        if limits == self._limits:  # the path view's fixed camera: nothing to redo
            return
        if half_w != self._half_w:  # scale-dependent sizes: once per follow run or episode
            self._half_w = half_w
            self._grid = _grid_step(2.0 * max(half_w, half_h))
            self._grid_text.set_text(f"grid {_format_metres(self._grid)}")
            m_per_px = 2.0 * half_w / self.width
            self._arrow_len = min(max(_ARROW_M, _ARROW_MIN_PX * m_per_px), half_w / 12.0)
        self._limits = limits
        self._ax.set_xlim(limits[0], limits[1])
        self._ax.set_ylim(limits[2], limits[3])
        self._grid_lines.set_segments(self._grid_segments(*limits))

    def _grid_segments(self, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        """(n, 2, 2) grid lines [m] at multiples of the grid step covering the window."""
        g = self._grid
        xs = np.arange(math.ceil(x0 / g), math.floor(x1 / g) + 1) * g
        ys = np.arange(math.ceil(y0 / g), math.floor(y1 / g) + 1) * g
        seg = np.empty((xs.size + ys.size, 2, 2))
        seg[: xs.size, :, 0] = xs[:, None]
        seg[: xs.size, :, 1] = (y0, y1)
        seg[xs.size :, :, 0] = (x0, x1)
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
        # so the grid is a LineCollection recomputed from the limits in _set_camera().
        ax.set_axis_off()
        ax.set_aspect("auto")  # the limits already have the frame's aspect ratio
        ax.set_autoscale_on(False)
        self._grid_lines = LineCollection([], colors="#ececec", linewidths=0.8, zorder=0)
        ax.add_collection(self._grid_lines, autolim=False)
        # Under the desired triangle (its fill covers the centroid, as in Fig. 3).
        self._path_line = Line2D(self._path[:, 0], self._path[:, 1], color=PATH_COLOUR, linewidth=4.0,
                                 solid_capstyle="round", zorder=0.5, visible=self.show_path)
        ax.add_line(self._path_line)
        self._desired_patch = Polygon(np.zeros((3, 2)), closed=True, facecolor=DESIRED_FILL,
                                      edgecolor=DESIRED_EDGE, linewidth=1.0, zorder=1,
                                      visible=self.show_desired)
        ax.add_patch(self._desired_patch)
        self._trails = []
        self._markers = []
        colours = self._colours()
        for colour in colours:
            line = Line2D([], [], color=colour, linewidth=1.0, zorder=2, solid_capstyle="round")
            ax.add_line(line)
            self._trails.append(line)
        self._centroid_line = Line2D([], [], color=CENTROID_COLOUR, linewidth=1.2, zorder=2.5)
        ax.add_line(self._centroid_line)
        self._reference_line = Line2D([], [], color=REFERENCE_COLOUR, linewidth=1.5, linestyle=":",
                                      zorder=2.4)
        ax.add_line(self._reference_line)
        self._walls = LineCollection([], colors=OBSTACLE_COLOUR, linewidths=3.0, zorder=0.8,
                                     capstyle="round")
        ax.add_collection(self._walls, autolim=False)
        self._circles: list[Any] = []
        self._actual_line = Line2D([], [], color=ACTUAL_EDGE, linewidth=1.5, linestyle=(0, (5, 3)),
                                   zorder=3)
        ax.add_line(self._actual_line)
        for colour in colours:
            marker = Polygon(np.zeros((4, 2)), closed=True, facecolor=colour, edgecolor="black",
                             linewidth=0.8, zorder=4)
            ax.add_patch(marker)
            self._markers.append(marker)
        text_kw = {"transform": ax.transAxes, "fontsize": 11, "zorder": 6}
        # a pale box keeps the time legible over trails and paths
        self._time_text = ax.text(0.02, 0.98, "", ha="left", va="top", family="monospace",
                                  bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none",
                                        "pad": 2.0}, **text_kw)
        self._grid_text = ax.text(0.98, 0.02, "", ha="right", va="bottom", color="#808080",
                                  **{**text_kw, "fontsize": 9})
        self._legend = self._legend_overlay() if self.show_legend else None
        self._fig, self._canvas, self._ax = fig, canvas, ax
        self._limits: tuple[float, float, float, float] | None = None
        self._half_w: float | None = None

    def _colours(self) -> list[str]:
        """Each robot's marker and trail colour: R1-R3 the paper's, the followers grey."""
        return [*ROBOT_COLOURS, *[FOLLOWER_COLOUR] * (self.num_robots - 3)]

    def _draw_obstacles(self) -> None:
        """Replace the drawn obstacles by the episode's (static: drawn once per reset)."""
        from matplotlib.patches import Circle

        for patch in self._circles:
            patch.remove()
        self._circles = []
        obs = self._obstacles
        if obs is None:
            self._walls.set_segments([])
            return
        self._walls.set_segments(obs.segments.reshape(-1, 2, 2))
        for cx, cy, r in obs.circles:
            patch = Circle((cx, cy), r, facecolor=OBSTACLE_COLOUR, edgecolor="none", zorder=0.8)
            self._ax.add_patch(patch)
            self._circles.append(patch)

    def _legend_overlay(self) -> tuple[slice, slice, np.ndarray, np.ndarray] | None:
        """The legend drawn once on a transparent canvas of the frame's size: (rows, cols,
        premultiplied RGB, 1 - alpha) of its bounding box. A matplotlib legend lays out its
        boxes at every draw, which tripled the frame time; compositing costs ~0.1 ms."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles: list[Any] = []
        if self.show_desired:
            handles.append(Patch(facecolor=DESIRED_FILL, edgecolor=DESIRED_EDGE, label="desired formation"))
        handles.append(Line2D([], [], color=ACTUAL_EDGE, linewidth=1.5, linestyle=(0, (5, 3)),
                              label="actual formation"))
        if self.show_path:
            handles.append(Line2D([], [], color=PATH_COLOUR, linewidth=4.0, label="desired path"))
        handles.append(Line2D([], [], color=CENTROID_COLOUR, linewidth=1.2, label="centroid trail"))
        handles += [Line2D([], [], color=c, marker=">", markersize=6, markeredgecolor="black",
                           markeredgewidth=0.6, linewidth=1.0, label=f"R{i + 1}")
                    for i, c in enumerate(ROBOT_COLOURS)]
        if self.num_robots > 3:
            handles.append(Line2D([], [], color=FOLLOWER_COLOUR, marker=">", markersize=6,
                                  markeredgecolor="black", markeredgewidth=0.6, linewidth=1.0,
                                  label=f"R4-R{self.num_robots}"))
        fig = Figure(figsize=((self.width + 1e-4) / _DPI, (self.height + 1e-4) / _DPI), dpi=_DPI,
                     facecolor=(1.0, 1.0, 1.0, 0.0))
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        ax.legend(handles=handles, loc="lower left", fontsize=7, ncol=2, framealpha=0.8,
                  handlelength=1.6, columnspacing=0.8, borderpad=0.4, labelspacing=0.3)
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba()).astype(np.float32)  # straight (not premultiplied)
        drawn = np.argwhere(rgba[:, :, 3] > 0)
        if drawn.size == 0:  # a frame too small to hold any of it
            return None
        (r0, c0), (r1, c1) = drawn.min(axis=0), drawn.max(axis=0) + 1
        box = rgba[r0:r1, c0:c1]
        alpha = box[:, :, 3:] / 255.0
        return slice(r0, r1), slice(c0, c1), box[:, :, :3] * alpha, 1.0 - alpha
