# TQC (sb3-contrib, --algo tqc) on DrillString-v0: SAC's recipe (agents/hyperparams/sac.yml: 0.1 s tick,
# 25-step targets, the PI warm-up, a linear actor, WOB_ref and w_ref drawn per episode) with TQC's truncated
# quantile critics (5 critics x 25 quantiles, the top 2 per critic dropped: Kuznetsov et al. 2020). Not
# tuned to a result.
DrillString-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, randomize: {wob_kn: [100, 160], rpm: [80, 120]}}
  eval_freq: 20000
  eval_wob_kn: [100, 120, 140, 160]
  checkpoint_freq: 100000
  obs_history: {lags_s: [0.5, 1.0, 1.5, 2.0]}
  warmup: {kp: [0, 1000], ki: [0, 300], noise: 0.1}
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
    top_quantiles_to_drop_per_net: 2
    policy_kwargs: "dict(net_arch=dict(pi=[], qf=[64, 64]), n_critics=5, n_quantiles=25)"
