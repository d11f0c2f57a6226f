# Not in the paper: how bad may the expert be before trusting it stops paying off?  The
# expert is degraded during training only (tte.algorithms.degradation); every agent is
# evaluated alone on the clean env (residual RL, which needs the expert at deployment, with
# the clean expert).  Three axes around the clean MPC: a fixed action bias b ~ U(-σ, σ)
# drawn per training seed, observation noise o + σ·std_o ⊙ N(0, I) seen by agent and expert
# (std_o from a warm-up pass of the clean expert), and the MPC's model pole half-length σ
# (metres; the env's is 0.5).  td3 and temporl use no expert: they run once, as references.
name: degrade
in_paper: false                        # not in the paper: its "paper" scale is this project's full protocol
description: >
  CartPole with a degraded MPC expert (action bias, observation noise, model mismatch):
  Ours, DAgger, JSRL, IBRL and residual RL in every cell; TD3 and TempoRL once as references.
grid:
  method: [ours, dagger, jsrl, ibrl, residual, td3, temporl]
  expert: [mpc]
  env: [cartpole]
  degrade:
    - {kind: none}
    - {kind: bias, sigma: 0.25}
    - {kind: bias, sigma: 0.5}
    - {kind: obs_noise, sigma: 0.15}
    - {kind: obs_noise, sigma: 0.3}
    - {kind: mismatch, sigma: 0.3}
    - {kind: mismatch, sigma: 0.15}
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
    seeds_per_trial: 3                 # a cell's 3 seeds of each method train as one pack (--pack-seeds 1 undoes it)
    overrides: {sample_chunk: 1}
  smoke:                               # every cell, fewer methods: minutes on 2 cores
    methods: [ours, residual, td3]
    steps: 500
    beta_horizon: 500
    seeds: 1
    eval_interval: 250
    eval_episodes: 1
    steps_per_iteration: 250
    checkpoint_every: 2
    overrides: {learning_starts: 250}
service:
  experts: [mpc, mpc_mismatched, mpc_mismatched_strong]
  replicas: 1
plot:                                  # tte plot's curves: one panel per kind (td3, temporl: none)
  panels: [degrade_kind]
  lines: [method, degrade_sigma]
