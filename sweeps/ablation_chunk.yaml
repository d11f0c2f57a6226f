# Updates that lag acting: Ours with the learner's default of 8 skip decisions acted per round
# of updates (up to 8·J real env steps before their updates run) against one decision per
# round (sample_chunk=1, the paper scale's setting).  The one-decision line is the cartpole
# sweep's Ours, trial for trial, so `tte plot ablation_chunk --include cartpole` draws the two.
name: ablation_chunk
in_paper: false                        # not in the paper: its "paper" scale is this project's full protocol
description: >
  Ours on CartPole with the MPC expert, 8 skip decisions acted per round of updates
  (sample_chunk=8) instead of 1 (the cartpole sweep's Ours).
grid:
  method: [ours]
  expert: [mpc]
  env: [cartpole]
seeds: 3
beta_horizon: 100000                   # T of the beta schedule: the paper's CartPole budget, whatever --steps
threshold: 500
scales:
  paper:
    steps: 100000
    eval_interval: 5000
    eval_episodes: 10                  # the cartpole sweep's protocol: 10 episodes every 5k steps
    held_out_episodes: 20              # as each trial finishes: its final policy and its expert on 20 shared episodes
    checkpoint_every: 10
    overrides: {sample_chunk: 8}
  smoke:                               # plumbing check: minutes on 2 cores
    steps: 1000
    beta_horizon: 1000                 # smoke: the expert-only phase fits its 1000 steps
    seeds: 2
    eval_interval: 250
    eval_episodes: 2
    steps_per_iteration: 250
    checkpoint_every: 2
    overrides: {learning_starts: 250, sample_chunk: 8}
service:
  experts: [mpc]
  replicas: 1
plot:
  panels: [env, expert]
  lines: [method, sample_chunk]
