"""The formation env for Ray RLlib (the ``ray`` extra: ``pip install formation-env[ray]``).

    from formation_env.rllib import ENV_NAME, multi_agent, register
    register()                                   # in the driver; Ray ships it to the env runners
    config = (PPOConfig().environment(ENV_NAME, env_config={"scenario": "train",
                                                            "action_layer": "residual"})
              .multi_agent(**multi_agent()))     # one policy shared by the three robots

The env is :func:`formation_env.parallel_env` (``env_config``: its keyword arguments)
behind RLlib's own ``ParallelPettingZooEnv``: a MultiAgentEnv whose agents are the robots
``robot_0..2``, stepped together, the reward shared. Why not the batched core behind the
env runners: RLlib's multi-agent env runner does per-agent Python bookkeeping (episodes,
connectors, one module call per step) that costs more than our N = 1 step, so a batched
env would not change the sampled rate much; ``benchmarks/rllib_throughput.py`` measures
the split (the README gives the figures). Scale out with more env runners instead.

Nothing here imports Ray until a function is called, so ``import formation_env`` stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["ENV_NAME", "SHARED_POLICY", "env_creator", "multi_agent", "policy_mapping_fn", "register"]

#: the name :func:`register` registers the env under (``PPOConfig().environment(ENV_NAME)``)
ENV_NAME = "formation_env"
#: the one policy (RLModule id) every robot maps to
SHARED_POLICY = "shared"


def _require_ray() -> None:
    try:
        import ray.rllib  # noqa: F401
    except ImportError as exc:
        raise ImportError("formation_env.rllib needs Ray RLlib: pip install 'formation-env[ray]'") from exc


def env_creator(env_config: dict[str, Any] | None = None) -> Any:
    """RLlib's env creator: ``ParallelPettingZooEnv(parallel_env(**env_config))``. RLlib
    passes an EnvContext (a dict with the runner's worker and vector indices as attributes);
    only its items are the env's arguments."""
    _require_ray()
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from formation_env.envs.parallel import parallel_env

    return ParallelPettingZooEnv(parallel_env(**dict(env_config or {})))


def register(name: str = ENV_NAME) -> str:
    """Register :func:`env_creator` with Ray Tune's registry under ``name`` (what
    ``config.environment(name)`` looks up); returns ``name``. Call it in the driver before
    building the algorithm: Ray ships the registry to every env runner."""
    _require_ray()
    from ray.tune.registry import register_env

    register_env(name, env_creator)
    return name


def policy_mapping_fn(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """Every robot to :data:`SHARED_POLICY` (RLlib's mapping-function signature)."""
    return SHARED_POLICY


def multi_agent() -> dict[str, Any]:
    """The ``AlgorithmConfig.multi_agent`` arguments of a policy shared by the robots: the
    robots are interchangeable (each observes its own one-hot index), as with SB3, where
    each robot is one VecEnv slot of one policy."""
    return {"policies": {SHARED_POLICY}, "policy_mapping_fn": policy_mapping_fn}
