"""Running sweeps on Ray: Tune runner, trainables, expert services, Ray start-up.

- :mod:`~tte.platform.run.runner`: ``run_sweep`` (Tune + MLflow tracking, resumable).
- :mod:`~tte.platform.run.grid`: a sweep's grid as Tune's ``param_space``; MLflow params.
- :mod:`~tte.platform.run.trainables`: the learner as a Tune trainable, and a synthetic one.
- :mod:`~tte.platform.run.resume`: which experiment a resume continues, the saved spec.
- :mod:`~tte.platform.run.ray_init`: connect to or start Ray; start the expert services.
- :mod:`~tte.platform.run.services`: experts as shared Ray actor services.
- :mod:`~tte.platform.run.tune_compat`: every use of Tune's private state, in one place.
"""
