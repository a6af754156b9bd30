# Direct policy search (CMA-ES) on DrillString-v0 (python train.py --algo cmaes; agents/direct/).
# One section per env id, like the SB3 YAMLs; every key is documented in agents/direct/config.py (DEFAULTS) and the
# policy keys in agents/direct/features.py (PolicyConfig).
#
# * one linear policy for every training scenario: WOB_ref 100-160 kN x omega_ref 80-120 rpm (12 scenarios,
#   100 s each from the paper's start), each generation = (popsize + 1 mean) x 12 rows of one vector env;
# * features: the PI terms (speed and angle error at mid-tick), the surface string torque T_s = T_t - J_t
#   dw_t/dt, the speed error 0.5 / 1 / 1.5 / 2 s ago, a start-up feed-forward exp(-t / 1 s), exp(-t / 3 s);
#   every feature scheduled on WOB_ref (hat functions on the paper WOBs 100/120/140/160 kN: one policy per
#   paper WOB, linearly interpolated between them) and linearly on omega_ref; both actions (torque, WOB):
#   2 x 10 features x 5 schedule functions = 100 parameters, cma's default popsize 17;
# * init dynwob: generation 0 is the paper's PI with dynamic WOB (eq. 3 + eq. 4, section 4.3 gains; Table 3
#   gains and K_w 1.2 at 100 kN), exactly, at each paper WOB -- a WARM-STARTED search. --init pi starts at the
#   Table 3 PI (also warm), --init zero from scratch (constant half torque). dynwob is the default because it
#   is the strongest paper baseline and the WOB gain it needs at 160 kN (action coefficient -0.65) is many
#   sigma0 away from 0;
# * stop at 300 generations, or when the best fitness improves by < 1e-4 (0.01 J points) in 40 generations.
# * sigma0 0.01 and a diagonal covariance (sep-CMA): measured at the dynwob start (12-scenario mean J
#   25.7 %), 8 candidates at sigma 0.05 scored 30-50 % and the search spent its first 10 generations shrinking
#   sigma; at 0.01 they score 25.6-31 %. In 100 dimensions the full covariance learns at ~2 mu_eff / N^2 =
#   0.1 % a generation, the diagonal ~N / 3 times faster: within a few hundred generations only it adapts.
DrillString-v0:
  generations: 600
  sigma0: 0.01
  cma_options: {CMA_diagonal: true}
  init: dynwob
  plateau_generations: 40
  plateau_tol: 1.0e-4
  policy:
    class: linear
    actions: [torque, wob]
    string_torque: true
    speed_lags_s: [0.5, 1.0, 1.5, 2.0]
    startup_tau_s: [1.0, 3.0]
    schedule_wob: hat
    wob_knots_kn: [100, 120, 140, 160]
    schedule_rpm: linear
  train_scenarios: {wob_kn: [100, 120, 140, 160], rpm: [80, 100, 120]}
  env_kwargs: {t_end: 100}
  # ROP rule of issue 10 (a policy must not buy J by drilling with less WOB): fitness += 3 x max(0, 0.975 - ROP
  # ratio) per scenario; 0.975 is above the best classical baseline's ROP ratio at every paper WOB (dynwob-tuned
  # 0.942-0.972). Without it the search (agents/pretrained/cmaes_v0) settled at -19 % WOB, ROP 0.78.
  penalties: {torque_rate: 0.0, wob_rate: 0.0, rop_shortfall: 3.0, rop_floor: 0.975}
  checkpoint_every: 1
  keep_checkpoints: 3

# The rig variant (issue 10 item 3): the same search on DrillStringRig-v0's actuation, sensors and
# randomization; seeds redrawn every generation so the policy cannot fit one noise realisation.
DrillStringRig-v0:
  generations: 300
  sigma0: 0.01
  cma_options: {CMA_diagonal: true}
  init: dynwob
  resample_seeds: true
  policy:
    class: linear
    actions: [torque, wob]
    string_torque: true
    speed_lags_s: [0.5, 1.0, 1.5, 2.0]
    startup_tau_s: [1.0, 3.0]
    schedule_wob: hat
    wob_knots_kn: [100, 120, 140, 160]
    schedule_rpm: linear
  train_scenarios: {wob_kn: [100, 120, 140, 160], rpm: [60, 90, 120]}
  env_kwargs: {t_end: 100}
  penalties: {rop_shortfall: 3.0, rop_floor: 0.975}
