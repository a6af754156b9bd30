algo: cmaes
env_id: DrillString-v0
seed: 0
hyperparams_file: agents/hyperparams/cmaes.yml
warm_started: true
generations: 600
popsize: null
sigma0: 0.01
init: torque=agents/pretrained/cmaes_v0,wob=dynwob
policy:
  class: linear
  actions:
  - torque
  - wob
  string_torque: true
  speed_lags_s:
  - 0.5
  - 1.0
  - 1.5
  - 2.0
  startup_tau_s:
  - 1.0
  - 3.0
  schedule_wob: hat
  wob_knots_kn:
  - 100
  - 120
  - 140
  - 160
  schedule_rpm: linear
train_scenarios:
  wob_kn:
  - 100
  - 120
  - 140
  - 160
  rpm:
  - 80
  - 100
  - 120
env_kwargs:
  t_end: 100
penalties:
  torque_rate: 0.0
  wob_rate: 0.0
  rop_shortfall: 3.0
  rop_floor: 0.975
eval_mean: true
resample_seeds: false
checkpoint_every: 1
keep_checkpoints: 3
plateau_generations: 0
plateau_tol: 0.0001
cma_options:
  CMA_diagonal: true
