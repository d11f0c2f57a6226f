"""MLflow tracking of sweeps: one parent run per sweep, one nested child run per trial.

- :mod:`~tte.platform.track.store`: the store (``runs/mlflow.db`` unless
  ``MLFLOW_TRACKING_URI`` is set), the tags that find runs again.
- :mod:`~tte.platform.track.results`: one Tune result -> the metrics logged, stepped on
  real env steps.
- :mod:`~tte.platform.track.callback`: the Tune callback that logs them, one ``log_batch``
  per result.
- :mod:`~tte.platform.track.read`: parent runs, trial runs and curves read back.

MLflow only: nothing here starts Ray or imports the runner.
"""
