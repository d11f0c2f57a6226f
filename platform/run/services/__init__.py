"""Experts as shared Ray services: one named (pool of) actor(s) per expert, many clients.

An expensive expert (the CasADi MPC) is hosted once per cluster by :class:`ExpertService`,
a named async Ray actor; the env runners of every trial reach it through an
:class:`ExpertClient`, which follows the expert protocol (``name``, ``act``, ``act_batch``)
and turns every failure (timeout, dead or restarting actor, missing service) into
:class:`tte.experts.ExpertUnavailable`, so the skip MDP falls back to j = 1 and the trial
goes on.

    handles = start_service("mpc", ExpertFactory("mpc"), num_replicas=2)   # driver
    config = build_config("ours", "cartpole", expert=ServiceExpertFactory("mpc"))
    service_metrics("mpc")   # flat floats for MLflow: latency, queue length, fallbacks

Naming: replica 0 is the actor ``name``; replica i > 0 is ``f"{name}#{i}"`` (all in
``namespace``).  Clients find the pool by probing those names.

Units: every ``*_ms`` value is milliseconds; ``*_s`` arguments are seconds.  Service
counters count since the replica's last (re)start; client counters are cumulative and
are reported to the service every ``report_interval_s``, so they survive restarts.

Modules: :mod:`~tte.platform.run.services.actor` (the service actor),
:mod:`~tte.platform.run.services.pool` (start, find, stop and read a service's replicas),
:mod:`~tte.platform.run.services.client` (the client experts and their factory).
"""

from tte.platform.run.services.actor import ExpertService, percentiles
from tte.platform.run.services.client import ExpertClient, ServiceExpertFactory
from tte.platform.run.services.pool import (
    replica_name,
    resolve_service,
    service_metrics,
    service_stats,
    start_service,
    stop_service,
)

__all__ = [
    "ExpertClient",
    "ExpertService",
    "ServiceExpertFactory",
    "percentiles",
    "replica_name",
    "resolve_service",
    "service_metrics",
    "service_stats",
    "start_service",
    "stop_service",
]
