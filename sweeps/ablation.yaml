# The critic the actor learns from: Ours with TempoRL's layout (a separate 1-step TD3 critic
# trains the actor; the skip critic only picks j) against the paper's (one twin skip critic
# Q̄ for both, Lemma 1).  The paper's layout is the cartpole sweep's Ours/mpc, trial for
# trial, so `tte plot ablation --include cartpole` draws the two side by side.
name: ablation
in_paper: false                        # not in the paper: its "paper" scale is this project's full protocol
description: >
  Ours on CartPole with the MPC expert, the actor trained by a separate 1-step critic
  (actor_critic=separate) instead of the skip critic (the cartpole sweep's Ours).
grid:
  method: [ours]
  expert: [mpc]
  env: [cartpole]
seeds: 5
beta_horizon: 100000                   # T of the beta schedule: the paper's CartPole budget, whatever --steps
threshold: 500
scales:
  paper:
    steps: 100000
    eval_interval: 5000
    eval_episodes: 10                  # 10 episodes every 5k steps (the paper evaluates during training, count and interval unstated)
    held_out_episodes: 20              # as each trial finishes: its final policy and its expert on 20 shared episodes
    checkpoint_every: 10
    overrides: {sample_chunk: 1, actor_critic: separate}
  smoke:                               # plumbing check: minutes on 2 cores
    steps: 1000
    beta_horizon: 1000                 # smoke: the expert-only phase fits its 1000 steps
    seeds: 2
    eval_interval: 250
    eval_episodes: 2
    steps_per_iteration: 250
    checkpoint_every: 2
    overrides: {learning_starts: 250, actor_critic: separate}
service:
  experts: [mpc]
  replicas: 1
plot:
  panels: [env, expert]
  lines: [method, actor_critic]
