"""Rendering shared by the single-formation faces (PettingZoo and Gymnasium)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from formation_env import geometry
from formation_env.errors import ConfigError, FormationEnvError, ResetNeeded
from formation_env.online.constants import NO_PLANNER

RENDER_MODES = ["human", "rgb_array"]

#: The render options and their defaults (see :meth:`RenderMixin.set_render_options`).
RENDER_DEFAULTS: dict[str, Any] = {"view": "follow", "follow_width": 8.0, "size": (480, 480),
                                   "trail": 200, "show_path": True, "show_desired": True,
                                   "show_legend": True}


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(f"unknown render_mode {render_mode!r}; known: {RENDER_MODES}")
    return render_mode


def _check_size(size: object) -> tuple[int, int]:
    """``size`` as (width, height) [px], or ConfigError naming the option."""
    try:
        w, h = size  # type: ignore[misc]
    except (TypeError, ValueError):
        w = h = None
    ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in (w, h))
    if not ok:
        raise ConfigError(f"size must be a (width, height) pair of integers >= 1 [px], got {size!r}")
    return int(w), int(h)


class RenderMixin:
    """``render()``/``close()`` for a face holding ``self.core`` (N = 1) and ``self.render_mode``.

    A frame shows the robots, the desired (shaded) and actual (dashed) formation triangles,
    the desired centroid path of the whole episode, the centroid's trail so far and the
    time (:mod:`formation_env.envs.render`). :meth:`set_render_options` chooses the camera
    (follow the formation, or frame the whole path), the frame size and what is drawn.
    ``rgb_array`` frames are (height, width, 3) uint8 of one size for every episode.
    """

    core: Any
    render_mode: str | None
    _renderer = None
    _render_opts: dict[str, Any] = RENDER_DEFAULTS  # never mutated: set_render_options copies
    _render_stale = True  # the desired path is (re)computed at the first render of an episode

    @property
    def render_options(self) -> dict[str, Any]:
        """The current render options (a copy; change them with :meth:`set_render_options`)."""
        return dict(self._render_opts)

    def set_render_options(self, **options: Any) -> None:
        """Change how :meth:`render` draws; options not given keep their current values.

        Args (keyword only; defaults in :data:`RENDER_DEFAULTS`):
            view: ``"follow"`` (default): the camera centres every frame on the formation
                centroid (the mean of the robots' positions), with a window
                ``follow_width`` metres wide. ``"path"``: a camera fixed for the episode
                that frames the whole desired path (the plan on the episode's time grid,
                t = 0, dt, ..., max_cycles dt), the desired formations along it and the
                robots' start, plus margins.
            follow_width: width [m] of the follow view's window (default 8; the height
                follows the frame's aspect ratio).
            size: ``(width, height)`` of the frames [px] (default (480, 480)); the same for
                every frame of every episode whatever the view, as video recorders need.
            trail: past positions drawn per robot (default 200 = 20 s; 0: none). The
                centroid trail always covers the episode so far.
            show_path: draw the desired centroid path (default True).
            show_desired: draw the desired formation triangle (default True).
            show_legend: draw the legend (default True).

        The options apply from the next :meth:`render` on (the trails restart there); they
        survive resets and :meth:`close`. Trails hold the positions of the ``render()``
        calls (every step with "human" or a video recorder). Behind Gymnasium's wrappers call
        ``env.unwrapped.set_render_options(...)``; on the AEC env likewise.

        Raises:
            ConfigError: naming the option if its name is unknown or its value is invalid
                (nothing is changed then).
        """
        unknown = sorted(set(options) - set(RENDER_DEFAULTS))
        if unknown:
            raise ConfigError(f"unknown render option(s) {unknown}; known: {sorted(RENDER_DEFAULTS)}")
        new = {**self._render_opts, **options}
        new["size"] = _check_size(new["size"])
        r = self._make_renderer(new)  # validates the others (no matplotlib yet)
        self.close()
        # normalised values (6 -> 6.0, numpy bools -> bool), as the renderer holds them
        self._render_opts = {"view": r.view, "follow_width": r.follow_width, "size": (r.width, r.height),
                             "trail": r.trail, "show_path": r.show_path, "show_desired": r.show_desired,
                             "show_legend": r.show_legend}
        self._renderer = r
        self._render_stale = True

    def render(self) -> np.ndarray | None:
        """Draw the current state: an (H, W, 3) uint8 frame ("rgb_array"), a window
        ("human", returns None) or None (no render_mode). See :meth:`set_render_options`."""
        if self.render_mode is None:
            return None
        s = self.core.signals
        if not s:
            raise ResetNeeded("render() before reset(); call reset() first")
        if self._renderer is None:
            self._renderer = self._make_renderer(self._render_opts, self.core.num_robots)
        core = self.core
        if self._render_stale:
            obstacles = core.obstacles[0] if core.has_obstacles else None
            self._renderer.reset(*self._episode_path(), obstacles=obstacles)
            self._render_stale = False
        changed = core._planner_code != NO_PLANNER  # the references' centroid off the plan: trailed
        frame = self._renderer.draw(s["pose"][0], geometry.inverse_n(s["q_des"][0], check=False),
                                    float(s["t"][0]), s["q_des"][0, :2] if changed else None)
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def _reset_render(self) -> None:
        self._render_stale = True
        if self.render_mode == "human":
            self.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._render_stale = True

    @staticmethod
    def _make_renderer(opts: dict[str, Any], num_robots: int = 3) -> Any:
        from formation_env.envs.render import FormationRenderer

        kw = {k: v for k, v in opts.items() if k != "size"}
        return FormationRenderer(width=opts["size"][0], height=opts["size"][1], num_robots=num_robots, **kw)

    def _episode_path(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(path (M, 2), bounds (R M, 2)) [m]: the desired centroid and robot positions of
        the current plan at t = k dt, k = 0..max_cycles (the episode's time grid)."""
        core = self.core
        m = core.max_cycles + 1
        try:
            # the plan is per formation: repeat formation 0 once per grid time
            q_des, _ = core.plan.select(np.zeros(m, dtype=np.intp))(np.arange(m) * core.dt)
        except FormationEnvError as exc:  # e.g. a custom path that stops: draw without it
            warnings.warn(f"render: no desired path drawn ({exc})", RuntimeWarning, stacklevel=3)
            return None, None
        if core.num_robots > 3:  # the followers' places on the same grid
            d, _ = core._followers_at(np.arange(m) * core.dt, np.zeros(m, dtype=np.intp))
            q_des = np.concatenate([q_des, d], axis=1)
        return q_des[:, :2], geometry.inverse_n(q_des, check=False).reshape(-1, 2)
