algo: sac
env_id: DrillStringRig-v1
seed: 0
hyperparams_file: agents/hyperparams/sac.yml
n_timesteps: 200000
policy: MlpPolicy
n_envs: 8
normalize:
  norm_obs: true
  norm_reward: true
env_kwargs:
  control_dt: 0.1
  torque_max_knm: 16
  sensor_delay_ticks: 1
  wob_penalty: 1.0
eval_env_kwargs: {}
eval_freq: 25000
eval_wob_kn: null
checkpoint_freq: 25000
obs_history:
  lags_s:
  - 0.5
  - 1.0
  - 1.5
  - 2.0
warmup:
  kp:
  - 0
  - 1000
  ki:
  - 0
  - 300
  noise: 0.1
hyperparameters:
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  n_steps: 25
  tau: 0.01
  learning_starts: 20000
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto_0.1
  policy_kwargs: dict(net_arch=dict(pi=[], qf=[64, 64]))
selection: env-random
n_eval_envs: 16
eval_episodes: 16
vec_env: native
