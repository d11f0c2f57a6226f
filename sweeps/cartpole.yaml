# Figures 2, 3 (left) and 6: constrained CartPole with a nearly optimal MPC expert and one
# whose model has the wrong pole length (0.3 m instead of 0.5 m).  td3 and temporl use no
# expert, so they run once per seed.
name: cartpole
description: >
  CartPole (moving constraints): Ours, Ours_O, TempoRL, TD3 with the MPC expert and the
  mismatched MPC expert (paper Fig. 2, 3, 6).
grid:
  method: [ours, td3, temporl, ours_o]
  expert: [mpc, mpc_mismatched]
  env: [cartpole]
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
  smoke:                               # whole cartpole smoke sweep: < 10 min on 2 cores
    steps: 1000
    beta_horizon: 1000                 # smoke: the expert-only phase fits its 1000 steps
    seeds: 2
    eval_interval: 250
    eval_episodes: 2
    steps_per_iteration: 250
    checkpoint_every: 2
    overrides: {learning_starts: 250}
service:
  experts: [mpc, mpc_mismatched]
  replicas: 1
plot:
  panels: [env, expert]
  lines: [method]
  labels: {ours/mpc: Ours, ours_o/mpc: Ours_O, ours/mpc_mismatched: Ours_M, ours_o/mpc_mismatched: Ours_O_M}
