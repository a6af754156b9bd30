# SAC on DrillString-v0 (rl-baselines3-zoo style: one section per env id). Surface observations only.
#
# What makes SAC tractable here (each was measured; see agents/pretrained/sac/README.md):
# * control_dt 0.1 s (1000 decisions per 100 s episode) instead of the env's default 0.01 s: the sampled
#   Table 3 PI loses < 0.2 J points at this tick, and a stick-slip period (~5 s) spans 50 decisions, not 500.
# * n_steps 25: 25-step TD targets (2.5 s of reward per backup). With 1-step targets a 0.1 s action barely
#   moves Q and SAC stalls at J ~ 70-100 %; with 25 it reaches ~12 % at 120 kN within 100k steps.
# * warmup: for the first learning_starts steps, PI controllers of random gains (agents/sb3/warmup.py) act
#   instead of uniform random actions; uniform random torque spins the bit up to many times the target and
#   leaves SAC on a stuck-bit plateau (J = 100 %) it does not leave.
# * torque_max_knm 16: the paper's PI never needs more than 15.2 kN m (160 kN).
# * randomize wob_kn over 100-160 kN so that one agent serves every paper WOB (trained at 120 kN only it
#   fails at the others); best model selected on the mean J over the four paper WOBs (eval_wob_kn).
# * 8 envs, 2 gradient steps per vector step: the simulator is cheap, the gradient steps are not.
# * a linear actor (net_arch pi: []) -- a PI law is linear in the surface observation -- and a 64x64 critic.
DrillString-v0:
  n_timesteps: 300000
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
    policy_kwargs: "dict(net_arch=dict(pi=[], qf=[64, 64]))"

# The rig variant (issue 10 item 3): the same agent on DrillStringRig-v0 -- its lags, slew limits, 1 % sensor
# noise and its randomization (WOB_ref 100-160 kN, omega_ref 60-120 rpm, start 50-90 rpm, friction and
# actuator lags scaled) on by default; evaluated (best-model selection) on the rig's nominal scenario. At a
# 0.1 s tick the rig's 20 ms sensor delay is taken as one tick (0.1 s: at least the rig's delay, never less).
DrillStringRig-v0: &rig_v0
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, sensor_delay_ticks: 1}
  eval_env_kwargs: {randomize: null}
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
    policy_kwargs: "dict(net_arch=dict(pi=[], qf=[64, 64]))"

# The rig agent of issue 16 (agents/pretrained/sac_rig_split): the v0 rig section on the anti-reverse rig
# (DrillStringRig-v1) with the ROP rule in the reward (wob_penalty 1, as sac_split) and the best model selected on
# the rig's own randomization at the protocol's selection seeds (selection env-random: 16 episodes from
# drill_env.protocol.SELECTION_SEEDS, never a rig-test seed). Training episodes draw the rig's randomization
# from the envs' own reset seeds (seed + i, inside TRAINING_SEEDS). 200k steps here; the shipped agent was then
# continued to 300k (train.py --resume <run> -n 300000; see the agent's README).
DrillStringRig-v1:
  <<: *rig_v0
  n_timesteps: 200000
  env_kwargs: {control_dt: 0.1, torque_max_knm: 16, sensor_delay_ticks: 1, wob_penalty: 1.0}
  eval_env_kwargs: {}
  eval_wob_kn: null
  selection: env-random
  eval_freq: 25000
  checkpoint_freq: 25000
  n_eval_envs: 16
