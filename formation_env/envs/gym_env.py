"""Centralised Gymnasium face: one agent drives all three robots.

Registered ids (``import formation_env`` registers them; ``formation_env.GYM_IDS``):

| id | scenario | action_layer | for |
|---|---|---|---|
| ``formation_env/Formation-v0`` | paper | velocity | the paper's Section V task, fixed episode |
| ``formation_env/FormationVelocity-v0`` | train | velocity | learning the whole robot command |
| ``formation_env/FormationCompensation-v0`` | train | compensation | learning the compensation layer |
| ``formation_env/FormationResidual-v0`` | train | residual | a residual on the adaptive compensator |
| ``formation_env/FormationPlanning-v0`` | train_obstacles | planning | steering around obstacles (80 s) |

``gymnasium.make(id, **kwargs)`` overrides any argument (e.g. ``residual_base="fixed"``,
``reward={"velocity": 1.0}``). Every id has ``max_episode_steps=600`` in its spec (800 for
FormationPlanning-v0: its scenario's 80 s): the TimeLimit that ``make`` adds ends an
episode at the same step as the env's own truncation (``max_cycles`` = duration / Ts), so
it changes nothing, and the env's step still reports
``episode_metrics``. With ``max_cycles`` above 600 also pass ``max_episode_steps`` (or -1,
no TimeLimit), or the TimeLimit cuts the episode short without ``episode_metrics``.
``gymnasium.make_vec(id, num_envs=n)`` (sync) works too; for SB3 training the batched
:func:`formation_env.envs.sb3.make_vec_env` is far faster.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from formation_env import MAX_EPISODE_STEPS
from formation_env.envs._rendering import RenderMixin, check_render_mode
from formation_env.envs.core import OBS_CLIP, make_core
from formation_env.errors import ResetNeeded
from formation_env.sim.rng import seed_key
from formation_env.validation import action_array

__all__ = ["FormationGymEnv"]


class FormationGymEnv(RenderMixin, gym.Env):
    """The formation task of :class:`formation_env.envs.parallel.FormationParallelEnv`, centralised.

    Observation: the R robots' observations concatenated, ``Box(-10, 10, (R D,), float32)``
    (robot 0 first; layout and scaling as in the PettingZoo env's docstring; R = 3 unless
    ``num_robots``). Action: ``Box(-1, 1, (2 R,), float32)`` = [u0, w0, u1, w1, ...]
    normalised, mapped as there. Reward: the sum of the robots' rewards. Starting state, episode end and
    arguments: as the PettingZoo env; ``info`` holds ``episode_metrics`` (IAE/ITAE of P_F
    and S_F) at the end of an episode.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str = "paper", action_layer: str = "velocity",
                 max_cycles: int | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        self.core = make_core(1, "Formation-v0", scenario=scenario, action_layer=action_layer,
                              max_cycles=max_cycles, **kwargs)
        self._done = True  # no episode running until reset()
        self._warned_limit = False
        self.render_mode = check_render_mode(render_mode)
        r = self.core.num_robots
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (r * self.core.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2 * r,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed_key(seed)  # our InputError, before Gymnasium's own seeding sees it
        self._check_time_limit(options)
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed, options=options)
        self._done = False
        self._reset_render()
        return obs.reshape(-1), {}

    def _check_time_limit(self, options: dict | None) -> None:
        """gymnasium.make wraps the registered ids in a TimeLimit of max_episode_steps (600 or
        the id's own, unless make was given another), which the env cannot see (make hands it a spec
        without the limit). Episodes longer than the registered limit are then cut, without
        episode_metrics: warn once, naming the fix."""
        if self.spec is None or self._warned_limit:
            return
        core = self.core
        scenario = options.get("scenario") if isinstance(options, dict) else None
        cycles = core.max_cycles if scenario is None else core.max_cycles_for(scenario)
        try:  # the registered limit (make's own override is not visible from here)
            limit = gym.spec(self.spec.id).max_episode_steps or MAX_EPISODE_STEPS
        except gym.error.Error:
            limit = MAX_EPISODE_STEPS
        if cycles > limit:
            self._warned_limit = True
            warnings.warn(f"{self.spec.id}: episodes of max_cycles={cycles} steps are cut at "
                          f"{limit} by gymnasium.make's TimeLimit unless make was given "
                          f"max_episode_steps={cycles}", stacklevel=3)

    def step(self, action: np.ndarray):
        if self._done:  # the same rule and message as the PettingZoo face
            raise ResetNeeded("step() before reset(); call reset() first" if not self.core.started
                              else "step() on a finished episode; call reset()")
        r = self.core.num_robots
        a = action_array(action, (2 * r,), "action", f"= {r} robots x [u, w]")
        obs, reward, term, trunc, info = self.core.step(a.reshape(1, r, 2))
        te, tr = bool(term[0]), bool(trunc[0])
        self._done = te or tr
        out: dict[str, Any] = {}
        if te or tr:
            out["episode_metrics"] = {k: float(v[0]) for k, v in self.core.episode_metrics().items()}
            out["episode_metrics"].update(collision=bool(info["collision"][0]),
                                          diverged=bool(info["diverged"][0]))
        constraints = self.core.constraints()
        if constraints is not None:  # safe-control-gym's keys: the three robots' constraints
            out.update(constraint_values=constraints[0][0].copy(),
                       constraint_violation=int(constraints[1][0]))
        if self.render_mode == "human":
            self.render()
        return obs.reshape(-1), float(reward[0].sum()), te, tr, out
