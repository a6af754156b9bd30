# CMA-ES from a classical start (issue 20 item 3): python train.py --algo cmaes --hyperparams
# agents/hyperparams/cmaes_from_classical.yml --max-minutes 10 --seed S. Keys: agents/direct/config.py (DEFAULTS).
#
# * init dynwob-tuned: generation 0 is the tuned dynamic-WOB baseline (baselines.tuning.tune at each paper WOB,
#   100 rpm) exactly at each paper WOB -- a classical start, not an earlier search;
# * the protocol's training split (train_scenarios: train = drill_env.protocol.TRAINING_GRID's 48 nodes, the
#   friction factors drawn from each reset seed);
# * a start-up-focused search: 30-s training episodes (the stuck start and the first stick-slip cycles, where
#   most of J is; 3.3x the generations of 100-s ones), the initial step 5x larger on the feed-forward
#   coefficients (bias, start-up exp(-t/tau): features of size 1 at the start, where the PI terms' are ~0.1)
#   and 3x on the string-torque feedback; the records (record_paper) are still 100-s paper episodes;
# * popsize 8 (half cma's default 17 for 100 parameters: twice the generations in a budget), IPOP restarts with
#   the population doubled from the best so far when the best fitness stalls for 12 generations;
# * the ROP rule as the shipped searches, fitness += 3 x max(0, floor - ROP ratio) per scenario, with the floor
#   0.93 for the 30-s episodes (their start-up drills slower: near dynwob-tuned, the 30-s ROP ratios on the
#   training grid were 0.81-0.94 where the 100-s paper ones were 0.94-0.99; at 0.975 the penalty was a third of
#   the fitness);
# * fitness relative: each training scenario's J + penalty over the start's (dynwob-tuned's), averaged -- every
#   scenario counts by its improvement, as "beats the baseline at every WOB" does; with the plain mean
#   (--params fitness=mean) the search let the easy 100-kN cases get worse while it cut the large J elsewhere;
# * record_paper: each generation's best also on the paper cases, what benchmarks/bench_train.py --time-to-beat
#   reads.
DrillString-v0:
  generations: 100000
  popsize: 8
  sigma0: 0.01
  cma_options: {CMA_diagonal: true}
  init: dynwob-tuned
  restarts: 4
  incpopsize: 2
  restart_from: best
  plateau_generations: 12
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
  train_scenarios: train
  env_kwargs: {t_end: 30}
  sigma_scale: {bias: 5, startup: 5, string_torque: 3}
  penalties: {torque_rate: 0.0, wob_rate: 0.0, rop_shortfall: 3.0, rop_floor: 0.93}
  fitness: relative
  record_paper: true
  checkpoint_every: 1
  keep_checkpoints: 2
# The rig (issue 16 item 4, issue 20 item 4): the same search on DrillStringRig-v1 (the drive's anti-reverse) --
# python train.py --algo cmaes --env DrillStringRig-v1 --hyperparams agents/hyperparams/cmaes_from_classical.yml
# --seed S --max-minutes 10 --params selection=env-random selection_every=5. What differs from v0:
# * init dynwob-tuned-env: the gains of evaluate.py's dynwob-tuned on the nominal rig at each paper WOB (100 rpm,
#   kernel search then the search through the env, which sees the lags, noise, delay and anti-reverse; cached);
#   the direct policy has no delay compensation, so generation 0 is near that baseline, not exactly it;
# * the training grid's 48 nodes with the rig's own randomization of the rest (friction, actuator lags) drawn from
#   each training reset seed (0-47, common random numbers across generations); selection (--params) on the rig's
#   own randomization from the protocol's selection seeds;
# * no paper record (the rig's paper cases would be randomized draws; the suite tool scores the snapshots).
DrillStringRig-v1:
  generations: 100000
  popsize: 8
  sigma0: 0.01
  cma_options: {CMA_diagonal: true}
  init: dynwob-tuned-env
  restarts: 4
  incpopsize: 2
  restart_from: best
  plateau_generations: 12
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
  train_scenarios: train
  env_kwargs: {t_end: 30}
  sigma_scale: {bias: 5, startup: 5, string_torque: 3}
  penalties: {torque_rate: 0.0, wob_rate: 0.0, rop_shortfall: 3.0, rop_floor: 0.93}
  fitness: relative
  record_paper: false
  checkpoint_every: 1
  keep_checkpoints: 2
