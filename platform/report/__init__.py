"""Reports from a sweep's results: load -> group -> metrics -> figures / tables / archive.

- :mod:`~tte.platform.report.plot`: ``tte plot``, the pipeline over the modules below.
- :mod:`~tte.platform.report.data`: a sweep's trials and their grouping (the data types).
- :mod:`~tte.platform.report.load`: trials from MLflow and the trial archive.
- :mod:`~tte.platform.report.group`: panels, lines, labels, thresholds, ``--include``.
- :mod:`~tte.platform.report.metrics`: curves, steps to threshold, AUC, bootstrap CIs.
- :mod:`~tte.platform.report.figures` / :mod:`~tte.platform.report.tables`: the PNGs,
  ``summary.md`` and ``curves.csv``.
- :mod:`~tte.platform.report.archive`: finished trials' records under ``results/``.
- :mod:`~tte.platform.report.trials`: trial dirs and checkpoints on disk.
- :mod:`~tte.platform.report.evaluate` / :mod:`~tte.platform.report.skipmap`: trained
  agents alone on seeded episodes; Fig. 4's skip lengths along trajectories.

Never imports Ray (so no RLlib) nor the runner: checkpoints are read by
:func:`tte.algorithms.checkpoint.load_policy`.
"""
