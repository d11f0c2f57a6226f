"""Tune's private state that the runner relies on (``tte.platform.run.tune_compat``): each
function against a tiny real Tuner, so that a Ray upgrade that moves what it edits or reads
fails here, not in a resumed sweep."""

from __future__ import annotations

import sys

import pytest
from ray import cloudpickle, tune

from tte.platform.run import tune_compat

# Ray workers cannot import this test module: ship its trainable and classes by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


class _Marker:
    """A grid value Tune cannot put in a trial config as is (not a primitive)."""

    def __init__(self, value: int) -> None:
        self.value = value


def _trainable(config):
    tune.report({"score": config["x"] + config["marker"].value})


class _RecordingCallback(tune.Callback):
    """A callback to find again in the restored Tuner."""


@pytest.fixture(scope="module")
def experiment(tmp_path_factory, ray_local):
    """A finished 2-trial experiment started 1 trial at a time, with a callback."""
    storage = tmp_path_factory.mktemp("tune")
    callback = _RecordingCallback()
    tuner = tune.Tuner(
        _trainable,
        param_space={"x": tune.grid_search([1, 2]), "marker": _Marker(10)},
        tune_config=tune.TuneConfig(max_concurrent_trials=1),
        run_config=tune.RunConfig(name="tiny", storage_path=str(storage), callbacks=[callback],
                                  verbose=0))
    results = tuner.fit()
    assert not results.errors, [r.error for r in results]
    assert sorted(r.metrics["score"] for r in results) == [11, 12]
    return storage / "tiny"


def test_set_saved_max_concurrent_edits_what_a_restore_reads(experiment):
    from ray.tune.search.basic_variant import BasicVariantGenerator

    assert tune_compat.set_saved_max_concurrent(experiment, 3)
    restored = BasicVariantGenerator()
    restored.restore_from_dir(str(experiment))  # what a restored Tuner's searcher does
    assert restored.max_concurrent == 3
    assert not tune_compat.set_saved_max_concurrent(experiment / "nothing-here", 3)


def test_restored_callbacks_is_the_list_the_restored_tuner_runs(experiment):
    tuner = tune.Tuner.restore(str(experiment), trainable=_trainable)
    callbacks = tune_compat.restored_callbacks(tuner)
    assert callbacks is not None
    assert [type(cb).__name__ for cb in callbacks] == ["_RecordingCallback"]
    callbacks.append("added")
    assert tune_compat.restored_callbacks(tuner)[-1] == "added"  # the list itself
    assert tune_compat.restored_callbacks(object()) is None  # no local state


def test_is_placeholder_recognises_tunes_placeholders():
    from ray.tune.impl.placeholder import create_resolvers_map, inject_placeholders

    resolvers = create_resolvers_map()
    config = inject_placeholders({"marker": _Marker(1), "fn": tune.sample_from(lambda spec: 1), "n": 3,
                                  "grid": tune.grid_search([_Marker(2), "text"])}, resolvers)
    assert tune_compat.is_placeholder(config["marker"])
    assert config["marker"][0] == "__ref_ph"
    assert tune_compat.is_placeholder(config["fn"]) and config["fn"][0] == "__fn_ph"
    values = config["grid"]["grid_search"]
    assert tune_compat.is_placeholder(values[0]) and not tune_compat.is_placeholder(values[1])
    assert not any(tune_compat.is_placeholder(v) for v in (3, "__ref_ph", ("a", "b"), None))


def test_one_line_faults_drops_only_the_tensorboard_loggers_list_value_warning(caplog):
    import ray.tune.logger.tensorboardx as tbx

    assert tbx.logger.name == tune_compat.TBX_LOGGER  # the logger Tune's TBX callback warns on
    with caplog.at_level("WARNING", logger=tune_compat.TBX_LOGGER), tune_compat.one_line_faults():
        tbx.logger.warning("You are trying to log an invalid value (ray/tune/tte/evaluations=[{}]) "
                           "via TBXLoggerCallback!")
        tbx.logger.warning("another warning")
    assert [r.getMessage() for r in caplog.records] == ["another warning"]
    with caplog.at_level("WARNING", logger=tune_compat.TBX_LOGGER):  # outside a sweep: kept
        tbx.logger.warning("You are trying to log an invalid value (x=[]) via TBXLoggerCallback!")
    assert len(caplog.records) == 2
