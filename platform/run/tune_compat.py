"""Every use of Ray Tune's private state, in one place (checked against Ray 2.61).

Tune has no public API for these four needs of a resumable sweep:

- :func:`set_saved_max_concurrent`: a restored Tuner keeps the trials-at-once limit of its
  first start (its trial generator's pickled state);
- :func:`restored_callbacks`: the callbacks a restored Tuner runs with (its ``tuner.pkl``);
- :func:`is_placeholder`: the token Tune puts in a trial config where an object of the
  ``param_space`` belongs, until it resolves it;
- :func:`one_line_faults`: Tune logs every trial failure with its traceback; a trial's own
  fault (:class:`~tte.algorithms.faults.TrialFault`) is logged as its one line instead.  Its
  TensorBoard logger also warns, with the whole value, that it cannot log a list of dicts
  (``tte/evaluations``, a pack's ``tte_pack``: MLflow and the archive hold them); that
  warning is dropped.

``tests/test_platform_tune_compat.py`` runs a tiny real Tuner and fails when one of them
no longer finds what it edits or reads.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tte.algorithms.faults import TrialFault, one_line

CHECKED_AGAINST = "2.61"  # the Ray version each function below was checked against


def set_saved_max_concurrent(exp_dir: Path, n: int) -> bool:
    """Make a restored run start up to ``n`` trials at once; False if it saved no state.

    A restored Tuner keeps the trials-at-once limit of its first start: Tune's trial
    generator saves it in ``basic-variant-state-*.json`` (a pickle) and restores it from the
    newest one (the last by name), so this rewrites that value there.
    """
    # checked against Ray 2.61: BasicVariantGenerator.CKPT_FILE_TMPL, its state dict's
    # "max_concurrent" key, and _load_newest_checkpoint taking max() of the file names
    from ray import cloudpickle
    from ray.tune.search.basic_variant import BasicVariantGenerator

    files = sorted(Path(exp_dir).glob(BasicVariantGenerator.CKPT_FILE_TMPL.format("*")))
    if not files:
        return False
    state = cloudpickle.loads(files[-1].read_bytes())
    if not isinstance(state, dict) or "max_concurrent" not in state:
        return False
    state["max_concurrent"] = n
    tmp = files[-1].with_name(f"tmp-{files[-1].name}")
    tmp.write_bytes(cloudpickle.dumps(state))
    tmp.replace(files[-1])
    return True


def every_trial_terminated(exp_dir: Path) -> bool:
    """Whether every trial of Tune experiment ``exp_dir`` ended TERMINATED in its saved state
    (a restore has nothing to continue); False if the state is missing or unreadable."""
    # checked against Ray 2.61: experiment_state-<date>.json (the newest by name) holds
    # "trial_data", one [trial state JSON, runtime JSON] pair per trial; the state's "status"
    import json

    files = sorted(Path(exp_dir).glob("experiment_state-*.json"))
    try:
        trials = json.loads(files[-1].read_text())["trial_data"] if files else []
        return bool(trials) and all(json.loads(state)["status"] == "TERMINATED"
                                    for state, _ in trials)
    except (OSError, ValueError, KeyError, TypeError):
        return False


def restored_callbacks(tuner: Any) -> list | None:
    """The callbacks list a restored Tuner will run with (what ``tuner.pkl`` saved): the
    list itself, so that appending to it adds a callback; None for a tuner without local
    state (a Ray Client tuner)."""
    # checked against Ray 2.61: Tuner._local_tuner (a TunerInternal) holds the RunConfig
    # it will fit with in _run_config
    run_config = getattr(getattr(tuner, "_local_tuner", None), "_run_config", None)
    if run_config is None:
        return None
    if run_config.callbacks is None:
        run_config.callbacks = []
    return run_config.callbacks


def is_placeholder(value: Any) -> bool:
    """Whether ``value`` is Tune's placeholder for an object of the ``param_space``.

    Tune swaps non-primitive grid values for ``("__ref_ph", hash)`` tuples (functions for
    ``("__fn_ph", hash)``) and swaps them back when it creates a trial; a restored run whose
    ``param_space`` is not given again never swaps them back.
    """
    # checked against Ray 2.61: ray.tune.impl.placeholder._RefResolver.TOKEN = "__ref_ph",
    # _FunctionResolver.TOKEN = "__fn_ph", get_placeholder() -> (TOKEN, hash)
    return (isinstance(value, tuple) and len(value) == 2 and str(value[0]).startswith("__")
            and str(value[0]).endswith("_ph"))


# checked against Ray 2.61: TuneController._trial_task_failure logs
# "Trial task failed for trial <trial>" with exc_info on this module's logger
TUNE_CONTROLLER_LOGGER = "ray.tune.execution.tune_controller"
TBX_LOGGER = "ray.tune.logger.tensorboardx"
_TBX_LIST_WARNING = "You are trying to log an invalid value"


class _OneLineFaults(logging.Filter):
    """A failure record whose exception is a :class:`TrialFault` (Ray's
    ``RayTaskError(NonFiniteEnvError)`` is one): its one line, without the traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, TrialFault):
            record.msg, record.args = f"{record.getMessage()}: {one_line(exc)}", ()
            record.exc_info = record.exc_text = None
        return True


class _NoListValueWarning(logging.Filter):
    """Drops the TensorBoard logger's warning that a list-valued result is not a scalar."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(_TBX_LIST_WARNING)


@contextlib.contextmanager
def one_line_faults() -> Iterator[None]:
    """While a sweep runs, Tune logs a trial's own fault as one line (and its TensorBoard
    logger does not print list-valued results it cannot log)."""
    log, only = logging.getLogger(TUNE_CONTROLLER_LOGGER), _OneLineFaults()
    tbx, quiet = logging.getLogger(TBX_LOGGER), _NoListValueWarning()
    log.addFilter(only)
    tbx.addFilter(quiet)
    try:
        yield
    finally:
        log.removeFilter(only)
        tbx.removeFilter(quiet)
