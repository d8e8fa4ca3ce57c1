# rl-zoo3 hyperparameters for formation-env (PPO on the registered residual id):
#
#   pip install -e ".[zoo]"
#   python -m rl_zoo3.train --algo ppo --env formation_env/FormationResidual-v0 \
#       --gym-packages formation_env --conf-file agents/zoo/formation.yml -f logs/ --seed 0
#
# The values are `formation-env train`'s (agents/train.py: ALGO_DEFAULTS["ppo"] and
# TrainConfig), converted from its native VecEnv (3 robot slots per formation, one shared
# policy) to this centralised Gymnasium env (one agent drives all 3 robots; one step = one
# formation step; the reward is the three robots' sum):
#   n_envs 16          = TrainConfig.num_envs (formations)
#   n_timesteps 1e6    = TrainConfig.timesteps 3e6 robot-slot steps / 3: the same experience
#   batch_size 512     = 1536 / 3: the same 8 minibatches per rollout of 16 x 256 steps
#   env_kwargs.reward  = TrainConfig.reward (velocity tracking weighted 1.0)
# tests/test_ecosystem.py checks these against agents/train.py.
formation_env/FormationResidual-v0:
  policy: MlpPolicy
  n_envs: 16
  n_timesteps: !!float 1e6
  normalize: false
  n_steps: 256
  batch_size: 512
  n_epochs: 5
  learning_rate: !!float 3e-4
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
  env_kwargs:
    reward:
      velocity: 1.0
