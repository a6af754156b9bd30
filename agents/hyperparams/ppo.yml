# PPO on DrillString-v0 (rl-baselines3-zoo style: one section per env id): the shipped agents/pretrained/ppo
# (`python train.py --algo ppo` trains it). From scratch; what makes PPO learn here (the ablation of
# benchmarks/ablation_ppo.py, table in agents/pretrained/ppo/README.md):
# * action_mode centred_torque -- a structure prior, no tuned controller: action 0 is T_0, the torque that
#   holds w_ref at the nominal friction (eq. 2 at w_ref, eq. 6 at WOB_ref), instead of T_max / 2 (which spins
#   the bit up to 10-20 x w_ref); the whole 0..16 kN m stays reachable. Action 1 is the WOB offset as before.
# * initial_mix -- 30 % of the episodes start as the paper's (sliding at the drawn initial speed), 20 % stuck
#   at rest, 50 % in the steady state at w_ref: the agent sees the states it must hold as well as the ones it
#   must leave. The evaluation (selection) episodes keep the paper's start.
# * observations not normalized (normalize: norm_obs false; the env's channels are already of order one):
#   VecNormalize's running statistics, dominated by the first run-away episodes (speed errors of 10-20 x),
#   squeeze the operating range to a sliver of its input.
# * wob_penalty 1 (the reward's WOB-shortfall term, as sac_rop / sac_split): the equal-ROP rule, so that the
#   agent does not buy its J by lowering the WOB (the hand config of before held it ~17 % low)
# * the protocol's train split (randomize "train": the training grid of drill_env.protocol) and best-model
#   selection on its selection seeds (selection: train-grid), never a test context.
DrillString-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: false, norm_reward: true}
  env_kwargs:
    control_dt: 0.1
    torque_max_knm: 16
    randomize: train
    action_mode: centred_torque
    initial_mix: {sliding: 0.3, stuck: 0.2, steady: 0.5}
    wob_penalty: 1.0
  selection: train-grid
  eval_freq: 20000
  n_eval_envs: 8
  checkpoint_freq: 50000
  # memory (issue 10): the observation plus itself 0.5 / 1 / 1.5 / 2 s ago (agents/sb3/obs_history.py) -- the
  # lags the direct-search policies use for the same reason: the surface sees the bit only through the
  # string's delayed torque and speed waves
  obs_history: {lags_s: [0.5, 1.0, 1.5, 2.0]}
  # tuned by search (issue 17): trial 7 of `train.py --algo ppo --optimize 14 --optimize-timesteps 120000
  # --optimize-seeds 2 --confirm-top 1 --confirm-timesteps 600000` (agents/sb3/optimize.py: the worst of 2
  # training seeds' best selection J at 120k steps, median pruning; 14 trials; trial 0 was the hand config of
  # before -- n_steps 512, batch 256, lr 3e-4, gamma 0.98, lambda 0.95, clip 0.2, log sigma0 -2, 64x64 -- so the
  # same command on this file starts its study from trial 7 instead)
  hyperparameters: &ppo_tuned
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
    policy_kwargs: "dict(log_std_init=-1.288393315214778, net_arch=dict(pi=[], vf=[64, 64]))"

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

# The same tuned PPO on the rig (issue 17: DrillStringRig-v1, the drive's anti-reverse): the v0 section's
# ingredients (centred torque, initial-state mix, raw observations, wob_penalty 1 for the equal-ROP rule) and
# hyperparameters, on the rig's own randomization (training episodes from the envs' reset seeds, inside the
# protocol's training seeds), best model selected on that randomization at the protocol's selection seeds
# (selection env-random: 16 episodes, never a rig-test seed).
DrillStringRig-v1:
  n_timesteps: 400000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: false, norm_reward: true}
  env_kwargs:
    control_dt: 0.1
    torque_max_knm: 16
    sensor_delay_ticks: 1
    action_mode: centred_torque
    initial_mix: {sliding: 0.3, stuck: 0.2, steady: 0.5}
    wob_penalty: 1.0
  eval_env_kwargs: {}
  eval_wob_kn: null
  selection: env-random
  eval_freq: 20000
  n_eval_envs: 16
  checkpoint_freq: 50000
  obs_history: {lags_s: [0.5, 1.0, 1.5, 2.0]}
  hyperparameters: *ppo_tuned
