# trust-the-expert: every target installs what it needs into .venv first (idempotent).
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

EXP ?= cartpole
SCALE ?= smoke
SEEDS ?=
STEPS ?=
PACK ?=
GPUS ?=
RESUME ?=
IN_PROCESS ?=
EPISODES ?= 50

SWEEP_ARGS = --scale $(SCALE) $(if $(SEEDS),--seeds $(SEEDS)) $(if $(STEPS),--steps $(STEPS)) \
             $(if $(PACK),--pack-seeds $(PACK)) $(if $(GPUS),--gpus-per-trial $(GPUS)) \
             $(if $(METHODS),--methods $(METHODS)) \
             $(if $(EXPERTS),--experts $(EXPERTS)) $(if $(BETAS),--betas $(BETAS)) $(if $(ENVS),--envs $(ENVS)) \
             $(if $(CELLS),--cells $(CELLS)) $(if $(RESUME),--resume) $(if $(IN_PROCESS),--in-process-experts) \
             $(foreach o,$(OVERRIDES),--override $(o))

.PHONY: help install test lint sweep report benchmark report-check repro repro-cartpole repro-ablation repro-lunarlander repro-wind repro-beta repro-degrade plot skipmap mlflow-ui expert band-configs experts-table \
        bench bench-expert bench-expert-batch bench-expert-calls bench-gpu bench-guided bench-hosting bench-learner bench-pack bench-pack-update bench-services bench-tracking clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | expand -t 18

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	@touch $(STAMP)

$(VENV)/.installed-bench: $(STAMP)
	$(PY) -m pip install -q -e ".[dev,bench]"
	@touch $@

install: $(STAMP)  ## create .venv and install the project (editable) with test tools

test: $(STAMP)  ## run the test suite (what CI runs)
	$(PY) -m pytest -q

lint: $(STAMP)  ## ruff
	$(VENV)/bin/ruff check .

sweep: $(STAMP)  ## run a sweep: make sweep EXP=cartpole [SCALE=smoke|paper] [SEEDS=] [STEPS=] [PACK=K] [GPUS=g] [METHODS=a,b] [EXPERTS=] [BETAS=] [ENVS=] [CELLS=none,bias:0.25] [OVERRIDES="k=v k=v"] [IN_PROCESS=1] [RESUME=1]
	$(PY) -m tte.platform.cli sweep $(EXP) $(SWEEP_ARGS)

repro: repro-cartpole repro-ablation repro-lunarlander repro-wind repro-beta  ## the reproduction runs of docs/results.md (days on 2 cores); re-run to continue (a fresh clone too)

repro-cartpole: $(STAMP)  ## claims 1-2: CartPole at the paper's protocol, 10 seeds x 1e5 steps (continues where it stopped)
	$(PY) -m tte.platform.cli sweep cartpole --scale paper --resume-or-start
	$(PY) -m tte.platform.cli plot cartpole

repro-ablation: $(STAMP)  ## the actor's critic (a separate 1-step critic, 5 seeds) and lagging updates (sample_chunk=8, 3 seeds), x 1e5 (vs repro-cartpole's Ours)
	$(PY) -m tte.platform.cli sweep ablation --scale paper --resume-or-start
	$(PY) -m tte.platform.cli plot ablation --include cartpole
	$(PY) -m tte.platform.cli sweep ablation_chunk --scale paper --resume-or-start
	$(PY) -m tte.platform.cli plot ablation_chunk --include cartpole

repro-lunarlander: $(STAMP)  ## claim 3: LunarLander without wind, 3 seeds x 3e5 steps (continues where it stopped; the windy trials: repro-wind)
	$(PY) -m tte.platform.cli sweep lunarlander --scale paper --seeds 3 --steps 300000 \
	    --methods ours,td3,temporl,dagger --envs lunarlander-nowind --resume-or-start
	$(PY) -m tte.platform.cli plot lunarlander

repro-wind: $(STAMP)  ## claim 4: LunarLander with wind, 3 seeds x 3e5 steps (continues where it stopped)
	$(PY) -m tte.platform.cli sweep wind --scale paper --seeds 3 --steps 300000 --resume-or-start
	$(PY) -m tte.platform.cli plot wind

repro-beta: $(STAMP)  ## claim 5: beta schedules on CartPole, 10 seeds x 1e5 steps (the paper schedule is Ours in repro-cartpole)
	$(PY) -m tte.platform.cli sweep beta --scale paper --betas linear,exponential,sinusoidal \
	    --resume-or-start
	$(PY) -m tte.platform.cli plot beta --include cartpole

repro-degrade: $(STAMP)  ## docs/benchmark.md: the degradation grid, 3 seeds x 1e5 steps per cell and method (days on 2 cores; continues where it stopped)
	$(PY) -m tte.platform.cli sweep degrade --scale paper --resume-or-start --in-process-experts
	$(PY) -m tte.platform.cli plot degrade --scale paper --finished-only
	$(PY) -m tte.platform.report.degrade_report

plot: $(STAMP)  ## figures + markdown table from the tracked runs: make plot EXP=cartpole
	$(PY) -m tte.platform.cli plot $(EXP)

report: $(STAMP)  ## regenerate every number of docs/results.md (and results/report/) from results/
	$(PY) -m tte.platform.report.document

benchmark: $(STAMP)  ## regenerate docs/benchmark.md (the degradation sweep) from results/degrade/trials/paper
	$(PY) -m tte.platform.report.degrade_report

report-check: $(STAMP)  ## fail if docs/results.md is out of date with results/
	$(PY) -m tte.platform.report.document --check

skipmap: $(STAMP)  ## Fig. 4: skip lengths along trajectories of a sweep's agents: make skipmap EXP=half
	$(PY) -m tte.platform.cli skipmap $(EXP)

mlflow-ui: $(STAMP)  ## MLflow UI on http://127.0.0.1:5000
	$(PY) -m tte.platform.cli mlflow-ui

expert: $(STAMP)  ## train the LunarLander PPO expert (RLlib PPO, no wind; the only trained expert)
	$(PY) -m tte.experts.train_ppo --exp lunarlander

band-configs: $(STAMP)  ## regenerate the CartPole band configurations the MPC solves
	$(PY) -m tte.envs.band_configs

experts-table: $(STAMP)  ## Table 1: every expert on every env variant -> results/experts.json
	$(PY) -m tte.experts.table --episodes $(EPISODES)

bench-expert: $(STAMP)  ## MPC solve times (chosen vs plain IPOPT) -> results/bench_expert.json
	$(PY) benchmarks/bench_expert.py

bench-learner: $(VENV)/.installed-bench  ## learner steps/s vs raw PyTorch and SB3 -> results/bench.json
	$(PY) benchmarks/bench_learner.py

bench-expert-batch: $(STAMP)  ## a 10-member pack's expert time per inner step, per-member vs batched calls, in process and via the service -> results/bench_expert_batch.json
	$(PY) benchmarks/bench_expert_batch.py

bench-expert-calls: $(STAMP)  ## cost of the expert's time budget per call and per trial -> results/bench_expert_calls.json
	$(PY) benchmarks/bench_expert_calls.py --out results/bench_expert_calls.json

bench-guided: $(STAMP)  ## what the expert's queries cost IBRL, residual RL and JSRL against TD3 -> results/bench_guided.json
	$(PY) benchmarks/bench_guided.py --out results/bench_guided.json

bench-hosting: $(STAMP)  ## the MPC as a shared service vs inside each trial: an IBRL pack's time, same records -> results/bench_hosting.json
	$(PY) benchmarks/bench_hosting.py --out results/bench_hosting.json

bench-pack: $(VENV)/.installed-bench  ## a 10-seed pack vs single-seed (steps/s, roofline, memory) -> results/bench.json
	$(PY) benchmarks/bench_learner.py --only rllib_td3 rllib_ours pack10_td3 pack10_ours pack10_ours_one_batch --steps 300

bench-pack-update: $(STAMP)  ## a 10-seed pack's update alone vs one seed's, eager and compiled, one core -> results/bench_pack_update.json
	$(PY) benchmarks/bench_pack_update.py

bench-gpu:  ## a K = 10 pack's update throughput on the GPU (torch alone; no install) -> results/bench_gpu.json
	$(if $(wildcard $(PY)),$(PY),python3) benchmarks/bench_gpu.py

bench-services: $(STAMP)  ## expert-service queries/s and latency -> results/bench_services.json
	$(PY) benchmarks/bench_services.py

bench-tracking: $(STAMP)  ## MLflow tracking callback vs Ray's MLflowLoggerCallback (store calls, s per result)
	$(PY) benchmarks/bench_tracking.py

bench: bench-expert bench-expert-batch bench-expert-calls bench-guided bench-hosting bench-learner bench-pack bench-pack-update bench-services  ## all benchmarks

clean:  ## remove local run data (MLflow DB, Ray results); keeps .venv and results/
	rm -rf runs
