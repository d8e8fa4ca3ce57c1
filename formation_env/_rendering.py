"""Rendering shared by the single-formation faces (PettingZoo and Gymnasium)."""

from __future__ import annotations

import numpy as np

from formation_env import geometry
from formation_env.errors import ConfigError, ResetNeeded

RENDER_MODES = ["human", "rgb_array"]


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(f"unknown render_mode {render_mode!r}; known: {RENDER_MODES}")
    return render_mode


class RenderMixin:
    """``render()``/``close()`` for a face holding ``self.core`` (N = 1) and ``self.render_mode``."""

    core: object
    render_mode: str | None
    _renderer = None

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        s = self.core.signals
        if not s:
            raise ResetNeeded("render() before reset(); call reset() first")
        if self._renderer is None:
            from formation_env.render import FormationRenderer

            self._renderer = FormationRenderer()
        frame = self._renderer.draw(s["pose"][0], geometry.inverse(s["q_des"][0], check=False),
                                    float(s["t"][0]))
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def _reset_render(self) -> None:
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
