# PPO on DrillString-v0 (rl-baselines3-zoo style: one section per env id).
# A 0.1 s control tick (1000 decisions per 100 s episode) instead of the env's default 0.01 s: the sampled
# Table 3 PI loses < 0.2 J points at this tick, and credit assignment over a stick-slip period (~5 s) needs
# 50 decisions rather than 500.
DrillString-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1}
  eval_freq: 20000
  checkpoint_freq: 100000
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
