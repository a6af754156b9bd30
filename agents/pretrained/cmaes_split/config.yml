algo: cmaes
env_id: DrillString-v0
seed: 2
hyperparams_file: agents/hyperparams/cmaes_from_classical.yml
warm_started: true
generations: 100000
popsize: 8
sigma0: 0.01
init: dynwob-tuned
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
train_scenarios: train
env_kwargs:
  t_end: 30
  randomize:
    friction_scale: 0.15
penalties:
  torque_rate: 0.0
  wob_rate: 0.0
  rop_shortfall: 3.0
  rop_floor: 0.93
eval_mean: true
resample_seeds: false
checkpoint_every: 1
keep_checkpoints: 2
plateau_generations: 12
plateau_tol: 0.0001
cma_options:
  CMA_diagonal: true
restarts: 4
incpopsize: 2
bipop: false
restart_from: best
selection: train-grid
selection_episodes: 16
selection_every: 5
record_paper: true
sigma_scale:
  bias: 5
  startup: 5
  string_torque: 3
fitness: relative
