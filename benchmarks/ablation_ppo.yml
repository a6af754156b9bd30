# The base of benchmarks/ablation_ppo.py's PPO variants: agents/hyperparams/ppo.yml as it was before issue 17
# (the plain PPO of the ablation), frozen here so that the ablation does not move with the shipped config.
DrillString-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, randomize: {wob_kn: [100, 160], rpm: [80, 120]}}
  eval_freq: 20000
  eval_wob_kn: [100, 120, 140, 160]
  checkpoint_freq: 100000
  # memory (issue 10): the observation plus itself 0.5 / 1 / 1.5 / 2 s ago (agents/sb3/obs_history.py) -- the
  # lags the direct-search policies use for the same reason: the surface sees the bit only through the
  # string's delayed torque and speed waves
  obs_history: {lags_s: [0.5, 1.0, 1.5, 2.0]}
  hyperparameters:
    n_steps: 512
    batch_size: 256
    n_epochs: 10
    learning_rate: 0.0003
    gamma: 0.98
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    use_sde: true
    sde_sample_freq: 4
    policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

