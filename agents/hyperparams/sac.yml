# SAC on DrillString-v0 (rl-baselines3-zoo style: one section per env id).
# A 0.1 s control tick (1000 decisions per 100 s episode) instead of the env's default 0.01 s: the sampled
# Table 3 PI loses < 0.2 J points at this tick, and credit assignment over a stick-slip period (~5 s) needs
# 50 decisions rather than 500. Small networks: the policy is a smooth map of 7 surface measurements.
DrillString-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {control_dt: 0.1}
  eval_freq: 10000
  checkpoint_freq: 50000
  hyperparameters:
    learning_rate: 0.001
    buffer_size: 200000
    batch_size: 256
    gamma: 0.98
    tau: 0.01
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 1
    ent_coef: auto
    policy_kwargs: "dict(net_arch=[64, 64])"
