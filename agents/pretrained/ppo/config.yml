algo: ppo
env_id: DrillString-v0
seed: 2
hyperparams_file: agents/hyperparams/ppo.yml
n_timesteps: 600000
policy: MlpPolicy
n_envs: 8
normalize:
  norm_obs: false
  norm_reward: true
env_kwargs:
  control_dt: 0.1
  torque_max_knm: 16
  randomize: train
  action_mode: centred_torque
  initial_mix:
    sliding: 0.3
    stuck: 0.2
    steady: 0.5
  wob_penalty: 1.0
selection: train-grid
eval_freq: 20000
n_eval_envs: 8
checkpoint_freq: 50000
obs_history:
  lags_s:
  - 0.5
  - 1.0
  - 1.5
  - 2.0
hyperparameters:
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0005056949114147481
  gamma: 0.95
  gae_lambda: 0.98
  clip_range: 0.3
  ent_coef: 0.007981527604500578
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: dict(log_std_init=-1.288393315214778, net_arch=dict(pi=[], vf=[64,
    64]))
eval_env_kwargs: {}
eval_episodes: 16
vec_env: native
