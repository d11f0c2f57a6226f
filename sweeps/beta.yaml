# β schedules of the DAgger-style regularisation (paper §4: the parameter-free schedule
# beat linear, decaying and sinusoidal ones).  constant uses value 0.5 (value 1 is Ours_O,
# already in the cartpole sweep).  The paper schedule is also the cartpole sweep's Ours/mpc,
# trial for trial, so `make repro-beta` runs only linear, exponential and sinusoidal and its
# plot borrows paper from there (`tte plot beta --include cartpole`).
name: beta
description: >
  Ours on CartPole with the MPC expert under five beta schedules: paper (1(t < T/20) then
  a floor of 0.05), linear, exponential (decaying), sinusoidal (the same floor), constant 0.5.
grid:
  method: [ours]
  expert: [mpc]
  env: [cartpole]
  beta_schedule: [paper, linear, exponential, sinusoidal, constant]
beta_kwargs:
  constant: {value: 0.5}
seeds: 10
beta_horizon: 100000                   # T of the beta schedule: the paper's CartPole budget, whatever --steps
threshold: 500
scales:
  paper:
    steps: 100000
    eval_interval: 5000
    eval_episodes: 10                  # 10 episodes every 5k steps (the paper evaluates during training, count and interval unstated)
    held_out_episodes: 20              # as each trial finishes: its final policy and its expert on 20 shared episodes
    checkpoint_every: 10
    overrides: {sample_chunk: 1}        # updates never lag acting by more than one skip
  smoke:                               # plumbing check: minutes on 2 cores
    steps: 1000
    beta_horizon: 1000                 # smoke: the expert-only phase fits its 1000 steps
    seeds: 2
    eval_interval: 250
    eval_episodes: 2
    steps_per_iteration: 250
    checkpoint_every: 2
    overrides: {learning_starts: 250}
plot:
  panels: [env, expert]
  lines: [beta_schedule]
