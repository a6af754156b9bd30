# PPO on DrillString-v0 (rl-baselines3-zoo style: one section per env id). The same env interface as
# agents/hyperparams/sac.yml (0.1 s tick, 16 kN m torque range, WOB randomized over 100-160 kN; see the
# notes there). Not tuned to a result: the shipped agent is SAC; this config is for comparison and for
# the training-throughput benchmark.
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

# The rig variant (issue 10 item 3): the same agent on DrillStringRig-v0 -- its lags, slew limits, 1 % sensor
# noise and its randomization (WOB_ref 100-160 kN, omega_ref 60-120 rpm, start 50-90 rpm, friction and
# actuator lags scaled) on by default; evaluated (best-model selection) on the rig's nominal scenario. At a
# 0.1 s tick the rig's 20 ms sensor delay is taken as one tick (0.1 s: at least the rig's delay, never less).
DrillStringRig-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, sensor_delay_ticks: 1}
  eval_env_kwargs: {randomize: null}
  eval_freq: 20000
  eval_wob_kn: [100, 120, 140, 160]
  checkpoint_freq: 100000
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
