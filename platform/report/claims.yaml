# The paper's claims (../../../shared/paper.md) and how the results report tests each one
# (`make report` -> docs/results.md and results/report/). A test compares two lines of the
# trial archive (a line: the trials of one method, expert and β schedule on one env) or an
# agent with its expert; its verdict comes from the rule in platform/report/claims.py.
#
# `paper` quotes the paper (its numbers are the paper's). `note` is this project's context
# and carries no digits: every number of the report is computed from results/.
#
# Test kinds: sooner (S reaches the threshold, sustained, in fewer steps than R; `factor`:
# by at least that many times), as_fast (S's AUC is at least R's over `factor`),
# higher_final / higher_auc (a seed of S ends higher / has the larger AUC than a seed of R),
# level_auc (S and R rise level: P(S has the larger AUC) within 1/2 ± `margin`, 0.25 unless set),
# above_expert / near_expert (S's final policies against S's expert on the shared
# evaluation episodes; near: within `tolerance` of the expert's score), not_hurt / hurt
# (S on the harder env reaches the threshold no later / later than R on the easier one;
# not_hurt is a non-inferiority test: P(S sooner)'s CI above 1/2 − `margin`, 0.25 unless set),
# skip_side (the skip policy's mean j where the half expert is good against where it is
# random), table1 (the experts' scores against the paper's). `needs_steps`: the claim is
# about training this long; a shorter budget is "not tested at budget". A claim's `key`
# names the test whose numbers the summary's "measured" cell and the claim's sentence in
# words show (else its first test); `also_threshold`: a lower return bar whose steps
# (sustained) the claim's table gives beside the threshold's.

claims:
  - id: "1"
    title: CartPole, nominal MPC expert
    figure: Fig. 2 (left), Fig. 6
    paper: >-
      Ours' median reaches a perfect 500 within 1e5 steps, faster than TD3 and TempoRL (level
      with each other); Ours_O trains high but evaluates poorly.
    sweep: cartpole
    figures: [cartpole/eval_return.png, cartpole/train_eval.png]
    command: make repro-cartpole
    note: >-
      The nominal MPC is nearly optimal here, so the claim is about speed and about the
      policy acting alone, not about beating the expert. The paper does not give the env's
      time step, force or observation, and how much a repeated action costs depends on
      them: the last test says as much about the env as about TempoRL. The table of skips
      shows how differently the two use them: after β's expert phase the DAgger gate lets Ours' skip
      policy choose only on the floor's share of its decisions, so for the rest of the run
      Ours acts one step per decision, as TD3 does, with the skip critic behind its actor,
      while TempoRL's skip policy picks a repeat length on every decision of the run. Whether
      Ours with more skips after that phase would rise faster is not measured here.
    key: Ours rises faster than TempoRL
    also_threshold: 300
    tests:
      - {kind: sooner, name: Ours holds 500 sooner than TD3,
         subject: {method: ours, expert: mpc}, reference: {method: td3}}
      - {kind: higher_auc, name: Ours rises faster than TD3,
         subject: {method: ours, expert: mpc}, reference: {method: td3}}
      - {kind: higher_auc, name: Ours rises faster than TempoRL,
         subject: {method: ours, expert: mpc}, reference: {method: temporl}}
      - {kind: higher_final, name: Ours_O evaluates below Ours,
         subject: {method: ours, expert: mpc}, reference: {method: ours_o, expert: mpc}}
      - {kind: level_auc, name: TempoRL rises level with TD3,
         subject: {method: temporl}, reference: {method: td3}}

  - id: "2"
    title: CartPole, mismatched MPC expert
    figure: Fig. 3 (left), Fig. 6
    paper: >-
      With the mismatched expert (model pole 0.3 m) Ours beats the expert and learns about as
      fast as with the nominal one.
    sweep: cartpole
    figures: [cartpole/eval_return.png, mismatch/eval_return.png]
    command: [make repro-cartpole, tte sweep mismatch --scale paper --seeds 3 --methods ours --resume-or-start, tte plot mismatch --scale paper]
    note: >-
      "About as fast" is the tolerance the test states: a P(larger) below one half still says
      that Ours_M is the slower of the two in most pairings of seeds. The mismatched MPC
      scores the maximum on the shared episodes, so no run can be above it there; the last
      test is a probe that is not in the paper: an expert whose model pole is much shorter,
      which fails often enough to leave room above it.
    also_threshold: 300
    tests:
      - {kind: above_expert, name: Ours_M above the mismatched expert,
         subject: {method: ours, expert: mpc_mismatched}}
      - {kind: as_fast, name: Ours_M about as fast as Ours, factor: 1.5,
         subject: {method: ours, expert: mpc_mismatched}, reference: {method: ours, expert: mpc}}
      - {kind: above_expert, name: "probe: Ours above a strongly mismatched expert", sweep: mismatch,
         subject: {method: ours, expert: mpc_mismatched_strong}}

  - id: "3"
    title: LunarLander without wind, PPO expert
    figure: Fig. 2 (right)
    paper: >-
      Ours reaches 200 in under a third of TD3's steps and about half of TempoRL's; it matches
      the expert by 300k steps, ending slightly above.
    sweep: lunarlander
    figures: [lunarlander/eval_return.png]
    command: make repro-lunarlander
    note: >-
      The paper's statement that TD3 and TempoRL need about twice that long to match the
      expert lies beyond this budget.
    tests:
      - {kind: sooner, name: Ours sooner than TD3, factor: 3,
         subject: {method: ours}, reference: {method: td3}}
      - {kind: sooner, name: Ours sooner than TempoRL, factor: 2,
         subject: {method: ours}, reference: {method: temporl}}
      - {kind: near_expert, name: Ours matches the expert by 300k, tolerance: 0.1,
         needs_steps: 300000, subject: {method: ours}}
      - {kind: above_expert, name: Ours ends slightly above the expert, needs_steps: paper,
         subject: {method: ours}}

  - id: "4"
    title: LunarLander with wind, PPO expert trained without wind
    figure: Fig. 3 (right)
    paper: >-
      Ours beats the expert; TempoRL is unaffected by the wind while TD3 is hurt; DAgger ends
      near the expert's score.
    sweep: wind
    figures: [wind/eval_return.png]
    command: make repro-wind
    note: >-
      Whether the wind hurts TD3 can only be judged where TD3 converges without wind.
    tests:
      - {kind: above_expert, name: Ours above the expert,
         subject: {method: ours}}
      - {kind: not_hurt, name: TempoRL not slowed by the wind,
         subject: {method: temporl}, reference: {method: temporl, sweep: lunarlander}}
      - {kind: hurt, name: TD3 slowed by the wind,
         subject: {method: td3}, reference: {method: td3, sweep: lunarlander}}
      - {kind: near_expert, name: DAgger ends near the expert, tolerance: 0.1,
         subject: {method: dagger}}

  - id: "5"
    title: β schedules on CartPole
    figure: section 4, text
    paper: >-
      The parameter-free schedule 1(t < T/20) performed best against linear, decaying and
      sinusoidal schedules.
    sweep: beta
    include: [cartpole]
    figures: [beta/eval_return.png, beta/beta_schedules.png]
    command: make repro-beta
    note: >-
      The paper gives no numbers for this comparison; the area under the evaluation curve
      measures the sample efficiency it is about.
    tests:
      - {kind: higher_auc, name: paper above linear,
         subject: {beta_schedule: paper}, reference: {beta_schedule: linear}}
      - {kind: higher_auc, name: paper above exponential,
         subject: {beta_schedule: paper}, reference: {beta_schedule: exponential}}
      - {kind: higher_auc, name: paper above sinusoidal,
         subject: {beta_schedule: paper}, reference: {beta_schedule: sinusoidal}}

  - id: "6"
    title: Where the skip policy trusts the half expert
    figure: Fig. 4
    paper: >-
      With the half expert (random actions where x < 0) the skip policy chooses longer skips
      where the expert is knowledgeable (x > 0).
    sweep: half
    figures: [half/skip_map.png]
    command: tte sweep half --scale paper --resume-or-start
    note: >-
      Each trial of the half sweep adds itself to the skip map as it finishes, and the
      figure is drawn again from every agent in `results/half/skip_map.json`; the test names
      the steps those agents trained.
    tests:
      - {kind: skip_side, name: longer skips where the half expert is good, needs_steps: paper,
         subject: {method: ours, expert: half}}

  - id: "7"
    title: The experts' scores (Table 1)
    figure: Table 1
    paper: >-
      The PPO expert trained without wind scores 272 without wind, 249 with wind 15 /
      turbulence 1.5 and 176 with wind 20 / turbulence 2.
    command: make experts-table
    note: >-
      Each cell is the mean over seeded episodes of one deterministic expert, not a seed
      statistic of a learner.
    tests:
      - {kind: table1, name: PPO expert's scores, expert: ppo, tolerance: 0.15,
         paper_scores: {ppo: {lunarlander-nowind: 272, lunarlander-wind: 249, lunarlander-maxwind: 176},
                        mpc: {cartpole: 500}}}

# Ablations: a choice of this learner the paper leaves open, measured side by side.  Same
# shape as a claim, with `question` (the choice in words) in place of `paper`; the report
# gives each a subsection of section 2.2 and words its verdicts without "reproduced".
ablations:
  - id: A1
    title: the critic the actor maximises
    question: >-
      The paper criticises the actor with the skip critic, Q̄(s, a, 1) = Q*(s, a) (Lemma 1).
      Does Ours learn faster that way than with TempoRL's layout, a separate one-step TD3
      critic for the actor?
    sweep: ablation
    include: [cartpole]
    figures: [ablation/eval_return.png]
    command: make repro-ablation
    note: >-
      Both lines run the current learner on the constrained CartPole with the nominal MPC and
      differ only in `actor_critic`; the skip critic's line is the cartpole sweep's Ours,
      trial for trial.
    key: the skip critic rises faster
    also_threshold: 300
    tests:
      - {kind: higher_auc, name: the skip critic rises faster,
         subject: {method: ours, expert: mpc, actor_critic: skip},
         reference: {method: ours, expert: mpc, actor_critic: separate}}
      - {kind: higher_final, name: the skip critic ends higher,
         subject: {method: ours, expert: mpc, actor_critic: skip},
         reference: {method: ours, expert: mpc, actor_critic: separate}}
  - id: A2
    title: updates that lag acting
    question: >-
      The paper does not say how acting and updating interleave. The learner acts a chunk of
      skip decisions and then runs their updates, one per real env step; by default a chunk
      is 8 decisions, so up to 8·J real steps are acted on a policy that their updates have
      not yet changed. Does Ours learn as fast with one decision per chunk (sample_chunk=1,
      the paper scale's setting)?
    sweep: ablation_chunk
    include: [cartpole]
    figures: [ablation_chunk/eval_return.png]
    command: make repro-ablation
    note: >-
      Both lines run the current learner on the constrained CartPole with the nominal MPC and
      differ only in `sample_chunk`; the one-decision line is the cartpole sweep's Ours, trial
      for trial. The line of longer chunks runs fewer seeds, enough to show a large effect and
      too few for an interval. What one decision per chunk costs in real steps per second is
      measured by `make bench-learner`, its rows with one decision per chunk beside the
      default's (`results/bench_sample_chunk.json` holds one run of them on LunarLander).
    key: one decision per chunk rises as fast
    also_threshold: 300
    tests:
      - {kind: higher_auc, name: one decision per chunk rises as fast,
         subject: {method: ours, expert: mpc, sample_chunk: 1},
         reference: {method: ours, expert: mpc, sample_chunk: 8}}
      - {kind: higher_final, name: one decision per chunk ends as high,
         subject: {method: ours, expert: mpc, sample_chunk: 1},
         reference: {method: ours, expert: mpc, sample_chunk: 8}}

# The pooled view of the summary: final returns over the expert's score on each task, for
# the methods every task ran (a performance profile and the IQM across tasks).
pooled:
  tasks:
    - {sweep: cartpole, expert: mpc}
    - {sweep: lunarlander, expert: ppo}
    - {sweep: wind, expert: ppo}
  methods: [ours, temporl, td3]

# The compute section: the sweeps whose paper-scale grids make the paper's protocol, and
# the machines it is projected onto (CPU cores that run one trial each; the learner is
# CPU-bound and was not measured on a GPU).
compute:
  # the grids of the repro targets (beta: the paper schedule is Ours of the cartpole grid)
  sweeps: [cartpole, lunarlander, {sweep: beta, beta_schedules: [linear, exponential, sinusoidal]}, half]
  machines:
    here: {name: this machine (2 cores), cores: 2}
    node: {name: "a 16-core node (a GPU unused)", cores: 16}
    cluster: {name: 8 such nodes, cores: 128}
