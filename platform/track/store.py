"""The MLflow store and the tags that find a sweep's runs in it.

Store: ``sqlite:///<runs>/mlflow.db`` unless ``MLFLOW_TRACKING_URI`` is set.  Experiment =
sweep name.  A parent run is found by ``tte.experiment_dir`` (its Tune experiment), a trial
run by ``tte.trial_id`` under its parent, so a resumed sweep reuses its runs.
"""

from __future__ import annotations

import os
from pathlib import Path

from tte.platform.locations import runs_dir

STEP_KEY = "tte/real_env_steps"
ATTEMPT_KEY = "tte/attempt"  # an attempt's id (its start time), in each of its results
RESTORED_KEY = "tte/restored_at_steps"  # the real env steps an attempt of a trial restored at
EVAL_STEP_KEY = "tte/eval_at_steps"
EVAL_PREFIX = "tte/eval_"
EVALUATIONS_KEY = "tte/evaluations"  # list of every evaluation of one iteration
TAG_ROLE, TAG_EXPERIMENT_DIR, TAG_TRIAL_ID = "tte.role", "tte.experiment_dir", "tte.trial_id"
TAG_ACTIVE_SINCE = "tte.active_since"  # ms since the epoch of the parent's last (re)start
TAG_ERROR = "tte.error"  # a failed trial's one-line error
PARENT_TAG = "mlflow.parentRunId"
# a seed pack's trial (docs/interfaces.md): result[PACK_KEY] holds one dict per member,
# each with MEMBER_STATUS (MEMBER_RUNNING or MEMBER_FAILED), its error and its seed
PACK_KEY, MEMBERS_KEY = "tte_pack", "members"  # the result's and config["tte"]'s key
MEMBER_RUNNING, MEMBER_FAILED = "running", "failed"
MEMBER_KEYS = ("seed", "status", "error")  # what a member's dict adds to a trial's tte dict


def default_tracking_uri() -> str:
    """``MLFLOW_TRACKING_URI`` or ``sqlite:///<runs>/mlflow.db`` (directory created)."""
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    db = runs_dir() / "mlflow.db"
    db.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{db}"


def client(tracking_uri: str | None = None):
    """An ``MlflowClient`` on ``tracking_uri`` (default :func:`default_tracking_uri`)."""
    import logging

    from mlflow.tracking import MlflowClient

    for name in ("mlflow.store.db.utils", "alembic"):  # "Creating initial tables..." chatter
        logging.getLogger(name).setLevel(logging.WARNING)
    return MlflowClient(tracking_uri=tracking_uri or default_tracking_uri())


def store_exists(tracking_uri: str | None = None) -> bool:
    """False for a ``sqlite:///`` store whose file does not exist (nothing tracked yet)."""
    uri = tracking_uri or default_tracking_uri()
    if uri.startswith("sqlite:///"):
        return Path(uri[len("sqlite:///"):]).is_file()
    return True


def quote(s: str) -> str:
    """``s`` inside single quotes of an MLflow filter string."""
    return s.replace("'", "\\'")
