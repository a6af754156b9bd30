# RecurrentPPO (sb3-contrib, --algo rppo) on DrillString-v0: PPO with an LSTM in the actor and the critic --
# memory without the hand-made observation history of ppo.yml (no obs_history here). The same env interface
# as ppo.yml (0.1 s tick, 16 kN m torque range, WOB_ref 100-160 kN and w_ref 80-120 rpm drawn per episode).
# Not tuned to a result: see the ablation in agents/pretrained/ppo/README.md.
DrillString-v0:
  n_timesteps: 500000
  policy: MlpLstmPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, randomize: {wob_kn: [100, 160], rpm: [80, 120]}}
  eval_freq: 20000
  eval_wob_kn: [100, 120, 140, 160]
  checkpoint_freq: 100000
  hyperparameters:
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    learning_rate: 0.0003
    gamma: 0.98
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    policy_kwargs: "dict(log_std_init=-2, net_arch=[64], lstm_hidden_size=64)"
