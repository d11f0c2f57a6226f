"""The learner's ``device``: ``"cpu"`` is the default bit for bit (single-seed and pack), the
update's tensors live on the population's device, ``"cuda"`` is refused with one line where
torch sees no CUDA device, and (where one exists) the CUDA path trains; ``bench_gpu.py`` runs."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tte.algorithms import population_update
from tte.algorithms.population import critic_input

from conftest import module_state, small_config

REPO = Path(__file__).resolve().parents[1]
CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_gpu", REPO / "benchmarks" / "bench_gpu.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = load_bench()


def trained_state(learner, updates: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """Member 0's state dict after ``updates`` updates on synthetic replay data."""
    replay = bench.synthetic_replay(2000, seed=seed)
    g = torch.Generator().manual_seed(seed)
    for _ in range(updates):
        learner.update(bench.sample(replay, learner.pop.size, 32, g))
    return learner.pop.member_state_dict(0)


# ---------------------------------------------------------------- cpu is the default, exactly

def test_single_seed_on_cpu_explicitly_is_the_default_bit_for_bit(ray_local):
    states = []
    for kw in ({}, {"device": "cpu"}):
        algo = small_config("ours", seed=1, **kw).build_algo()
        algo.train()  # 500 real steps, learning from step 200: about 300 updates
        states.append(module_state(algo))
        algo.stop()
    default, cpu = states
    assert default.keys() == cpu.keys()
    assert all(torch.equal(default[k], cpu[k]) for k in default)


def test_a_pack_on_cpu_explicitly_is_the_default_bit_for_bit(ray_local):
    states = []
    for kw in ({}, {"device": "cpu"}):
        algo = small_config("ours", member_seeds=[0, 1], **kw).build_algo()
        algo.train()
        assert algo.pack.learner.num_updates[0] > 0
        states.append([algo.pack.member_state_dict(k) for k in range(2)])
        algo.stop()
    for default, cpu in zip(*states, strict=True):
        assert all(torch.equal(default[k], cpu[k]) for k in default)


def test_a_population_on_cpu_explicitly_is_the_default_bit_for_bit():
    default = trained_state(bench.ours_population("cpu", k=2, hidden=(16, 16)), updates=4)
    pop = bench.ours_population("cpu", k=2, hidden=(16, 16))
    assert pop.pop.device == torch.device("cpu")
    fresh = pop.pop.member_state_dict(0)
    cpu = trained_state(pop, updates=4)
    assert all(torch.equal(default[k], cpu[k]) for k in default)
    assert any(not torch.equal(fresh[k], cpu[k]) for k in cpu)  # the updates changed it


# ---------------------------------------------------------------- where the update's tensors are

def test_the_update_sees_its_batch_and_weights_on_the_populations_device(monkeypatch):
    learner = bench.ours_population("cpu", k=2, hidden=(16, 16))
    seen: list[str] = []

    def recording(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        seen.extend([obs.device.type, act.device.type])
        return critic_input(obs, act)

    moved: list[str] = []
    original_to = torch.Tensor.to

    def recording_to(self, *args, **kwargs):
        moved.append(str(args[0]) if args else str(kwargs.get("device")))
        return original_to(self, *args, **kwargs)

    monkeypatch.setattr(population_update, "critic_input", recording)
    batch = bench.sample(bench.synthetic_replay(500), 2, 16, torch.Generator().manual_seed(0))
    monkeypatch.setattr(torch.Tensor, "to", recording_to)
    learner.update(batch)
    monkeypatch.undo()
    assert seen and set(seen) == {learner.pop.device.type}
    assert moved.count("cpu") >= len(batch)  # every column moved to the device once, in update
    weights = [p for net in learner.pop.nets.values() for p in net.parameters()]
    assert {p.device.type for p in weights} == {"cpu"}


def test_acting_returns_cpu_actions_whatever_the_device():
    pop = bench.ours_population("cpu", k=3, hidden=(16, 16)).pop
    a, j = pop.act(torch.zeros(3, 1, bench.OBS))
    assert a.device.type == j.device.type == "cpu"
    assert a.shape == (3, 1, bench.ACT) and j.shape == (3, 1)


# ---------------------------------------------------------------- refusals

def test_cuda_without_a_cuda_device_is_refused_in_one_line(monkeypatch):
    from tte.algorithms.rllib.build import check_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="device 'cuda' was asked for, but torch sees no CUDA") as refused:
        small_config("ours", device="cuda")
    assert "\n" not in str(refused.value)
    with pytest.raises(ValueError, match="device must be 'cpu' or 'cuda'"):
        check_device("tpu")
    assert check_device("cpu") == "cpu"


def test_the_cli_takes_the_device_keyword_now():
    from tte.platform.run import runner

    assert runner.learner_takes("device")


# ---------------------------------------------------------------- bench_gpu.py

def test_bench_gpu_measures_a_couple_of_updates_on_cpu():
    r = bench.measure("cpu", "eager", updates=2, warmup=1, k=2, hidden=(16, 16), batch=8, replay_rows=100)
    assert r["member_updates_per_s"] > 0 and r["losses_finite"]
    assert r["num_updates_per_member"] == 3
    assert bench.grid_hours(1e8 / 3600) == pytest.approx(1.0)


def test_bench_gpu_runs_without_ray_gymnasium_or_an_installed_project(tmp_path):
    """As on a GPU machine with torch alone: ``ray``, ``gymnasium`` and the installed ``tte``
    hidden, the script still imports its modules from the clone and writes its JSON."""
    out = tmp_path / "bench.json"
    hide = ("import sys, runpy\n"
            "class Hide:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'tte' or name.split('.')[0] in ('ray', 'gymnasium'):\n"
            "            raise ModuleNotFoundError(name)\n"
            "sys.meta_path.insert(0, Hide())\n"
            f"sys.argv = ['bench_gpu.py', '--device', 'cpu', '--modes', 'eager', '--updates', '1', "
            f"'--warmup', '1', '--threads', '1', '--out', {str(out)!r}]\n"
            f"runpy.run_path({str(REPO / 'benchmarks' / 'bench_gpu.py')!r}, run_name='__main__')\n")
    done = subprocess.run([sys.executable, "-c", hide], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(out.read_text())
    assert got["device"] == "cpu" and got["torch"] == torch.__version__
    assert got["runs"][0]["member_updates_per_s"] > 0 and "hours_at_best_rate" in got["lunarlander_grid"]


# ---------------------------------------------------------------- the real CUDA path

@CUDA
def test_a_population_on_cuda_updates_there_and_agrees_with_the_cpu():
    """Without target smoothing noise (the one draw whose stream differs on CUDA) the CUDA
    update is the CPU update to rounding."""
    states = {}
    for device in ("cpu", "cuda"):
        learner = bench.ours_population(device, k=2, hidden=(32, 32))
        learner.s = population_update.UpdateSettings(actor_critic="skip", target_noise=0.0)
        assert all(p.is_cuda == (device == "cuda") for net in learner.pop.nets.values()
                   for p in net.parameters())
        states[device] = trained_state(learner, updates=4)
    assert all(v.device.type == "cpu" for v in states["cuda"].values())
    assert max(float((states["cpu"][k] - states["cuda"][k]).abs().max()) for k in states["cpu"]) < 1e-3


@CUDA
def test_a_pack_trains_on_cuda(ray_local):
    algo = small_config("ours", member_seeds=[0, 1], device="cuda").build_algo()
    result = algo.train()["tte_pack"]
    assert all(m["status"] == "running" for m in result)
    assert algo.pack.pop.nets["pi"].weights[0].is_cuda
    algo.stop()


@CUDA
def test_a_single_seed_trial_trains_on_cuda(ray_local):
    algo = small_config("ours", device="cuda").build_algo()
    r = algo.train()["tte"]
    module = algo.learner_group._learner.module["default_policy"]
    assert next(module.parameters()).is_cuda
    assert r["real_env_steps"] >= 500
    algo.stop()


@CUDA
def test_bench_gpu_measures_on_cuda():
    r = bench.measure("cuda", "eager", updates=2, warmup=1)
    assert r["member_updates_per_s"] > 0 and r["losses_finite"]


def test_bench_pack_update_compares_a_packs_update_with_one_seeds(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_pack_update",
                                                  REPO / "benchmarks" / "bench_pack_update.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.main(["--rounds", "1", "--member-updates", "10", "--variants", "pack_groups_of_one",
                      "--out", str(tmp_path / "b.json")])
    assert sorted(out["member_updates_per_s"]) == ["pack_groups_of_one", "single"]
    assert out["vs_single"]["single"] == 1.0 and out["vs_single"]["pack_groups_of_one"] > 0
    assert json.loads((tmp_path / "b.json").read_text())["cpu"] == out["cpu"]
    with pytest.raises(SystemExit, match="not 'nope'"):
        bench.main(["--variants", "nope", "--out", str(tmp_path / "c.json")])
