# Not in the paper: a probe of claim 2 ("Ours beats the suboptimal expert").  The paper's
# mismatched MPC (model pole 0.3 m) is nearly perfect here (Table 1: 460.8, 500 on the 20
# evaluation episodes), which leaves nothing to beat; this MPC's model pole is 0.15 m, so
# it fails on about a quarter of the episodes (Table 1: 372.9).  Ours_O with it asks
# whether always trusting a poor expert hurts (Fig. 6's question).
name: mismatch
in_paper: false                        # not in the paper: its "paper" scale is this project's full protocol
description: >
  Ours and Ours_O on CartPole with a strongly mismatched MPC expert (model pole half-length 0.15 m
  instead of 0.5 m); a probe of claim 2, not one of the paper's runs.
grid:
  method: [ours, ours_o]
  expert: [mpc_mismatched_strong]
  env: [cartpole]
seeds: 10
beta_horizon: 100000                   # T of the beta schedule: the paper's CartPole budget, whatever --steps
threshold: 500
scales:
  paper:
    steps: 100000
    eval_interval: 5000
    eval_episodes: 10                  # as the cartpole sweep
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
service:
  experts: [mpc_mismatched_strong]
  replicas: 1
plot:
  panels: [env, expert]
  lines: [method]
  labels: {ours/mpc_mismatched_strong: Ours_M015, ours_o/mpc_mismatched_strong: Ours_O_M015}
