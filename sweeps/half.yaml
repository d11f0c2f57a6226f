# Fig. 4: Ours with the PPO expert and the "half" expert (PPO, but random actions where
# x < 0) on LunarLander without wind: does the skip policy learn where to trust?
name: half
description: >
  Ours on lunarlander-nowind with the PPO expert and the half expert (random for x < 0).
grid:
  method: [ours]
  expert: [ppo, half]
  env: [lunarlander-nowind]
seeds: 10
beta_horizon: 1000000                   # T of the beta schedule: the paper's LunarLander budget, whatever --steps
threshold: 200
scales:
  paper:
    steps: 1000000
    eval_interval: 10000
    held_out_episodes: 20              # as each trial finishes: its final policy and its expert on 20 shared episodes
    skipmap_episodes: 5                # and 5 episodes with its expert for Fig. 4 (results/half/skip_map.json, .png)
    checkpoint_every: 10                # every 10k steps: a stopped run loses < 10k steps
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
  panels: [env]
  lines: [method, expert]
