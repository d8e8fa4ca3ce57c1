"""The official API checkers on one env configuration (shared by the test modules): the
PettingZoo battery on the parallel and AEC envs, Gymnasium's and SB3's check_env on the
centralized view."""

import gymnasium as gym
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import formation_env


def check_every_face(kwargs: dict, parallel_cycles: int = 120, aec_cycles: int = 30) -> None:
    """Raise (the checkers' own errors) unless every face of ``formation_env`` built with
    ``kwargs`` passes its ecosystem's checker."""
    parallel_api_test(formation_env.parallel_env(**kwargs), num_cycles=parallel_cycles)
    parallel_seed_test(lambda: formation_env.parallel_env(**kwargs))
    api_test(formation_env.env(**kwargs), num_cycles=aec_cycles)
    env = gym.make("formation_env/Formation-v0", **kwargs)
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
