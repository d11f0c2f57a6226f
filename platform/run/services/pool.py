"""A service's pool of replicas: start (or join) it, find its replicas, stop it, and read
its stats (summed over replicas, flattened for MLflow).

Naming: replica 0 is the actor ``name``; replica i > 0 is ``f"{name}#{i}"`` (all in
``namespace``).  Clients find the pool by probing those names.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import ray
from ray.exceptions import RayActorError

from tte.experts import ExpertFactory
from tte.platform.run.services.actor import ExpertService, percentiles

_KEEP_ALIVE: dict[tuple[str, str], list[Any]] = {}


def replica_name(name: str, index: int) -> str:
    """The actor name of replica ``index`` of service ``name``."""
    return name if index == 0 else f"{name}#{index}"


def start_service(name: str, factory: Callable[[], Any] | str, *, num_replicas: int = 1,
                  namespace: str = "tte", max_restarts: int = -1, max_task_retries: int = 0,
                  num_cpus: float = 1.0, resources: dict[str, float] | None = None,
                  batching: bool = True, max_batch_size: int = 64, max_wait_s: float = 0.0005,
                  detached: bool = False, max_concurrency: int = 1000,
                  ready_timeout_s: float | None = 300.0) -> list[ray.actor.ActorHandle]:
    """Create (or join, ``get_if_exists``) the named service; returns one handle per replica.

    ``factory``: a picklable zero-arg callable returning an expert (e.g.
    ``ExpertFactory("mpc")``) or an expert name.  ``detached=False`` ties the actors to
    the driver's job (they die with it); ``True`` outlives it (``stop_service`` ends it).
    This process keeps the handles (a job-lifetime actor ends with its last handle).
    ``max_restarts=-1`` restarts a dead replica forever.  ``max_task_retries=0`` fails a
    request in flight when its replica dies instead of replaying it after the restart:
    the client has fallen back by then, so a replay would be a wasted solve.
    ``num_cpus`` is what each replica reserves (a solver wants a core).  Waits up to
    ``ready_timeout_s`` for the experts to be built (None: return at once).
    """
    if not ray.is_initialized():
        raise RuntimeError("start_service needs Ray: call ray.init() first")
    if num_replicas < 1:
        raise ValueError(f"num_replicas must be >= 1, got {num_replicas}")
    if isinstance(factory, str):
        factory = ExpertFactory(factory)
    opts: dict[str, Any] = dict(namespace=namespace, get_if_exists=True,
                                max_restarts=max_restarts, max_task_retries=max_task_retries,
                                num_cpus=num_cpus, max_concurrency=max_concurrency)
    if resources:
        opts["resources"] = dict(resources)
    if detached:
        opts["lifetime"] = "detached"
    handles = [
        ExpertService.options(name=replica_name(name, i), **opts).remote(
            factory, name=name, batching=batching, max_batch_size=max_batch_size,
            max_wait_s=max_wait_s)
        for i in range(num_replicas)
    ]
    _KEEP_ALIVE.setdefault((namespace, name), []).extend(handles)  # the first ones own them
    if ready_timeout_s is not None:
        ray.get([h.ready.remote() for h in handles], timeout=ready_timeout_s)
    return handles


def resolve_service(name: str, namespace: str = "tte") -> list[ray.actor.ActorHandle]:
    """Handles of every replica of ``name`` (ValueError if the service does not exist)."""
    handles = [ray.get_actor(replica_name(name, 0), namespace=namespace)]
    while True:
        try:
            handles.append(ray.get_actor(replica_name(name, len(handles)), namespace=namespace))
        except ValueError:
            return handles


def stop_service(name: str, namespace: str = "tte") -> int:
    """Kill every replica of ``name`` for good; returns how many were killed."""
    _KEEP_ALIVE.pop((namespace, name), None)
    try:
        handles = resolve_service(name, namespace)
    except ValueError:
        return 0
    for h in handles:
        ray.kill(h, no_restart=True)
    return len(handles)


def service_stats(name: str, namespace: str = "tte", timeout_s: float = 2.0) -> dict[str, Any]:
    """Stats of every replica and their sum, plus the clients' reported fallbacks.

    Keys: ``num_replicas``, ``available_replicas``, ``calls``, ``rows``, ``batches``,
    ``mean_batch_size``, ``queue_len``, ``solve_ms``/``latency_ms`` (percentiles over all
    replicas' recent windows), ``clients`` (every client that reported since a replica
    started: ``count``, ``calls``, ``fallbacks``, ``fallback_reasons``, ``rtt_ms``) and
    ``replicas`` (each replica's own stats, or ``{"available": False, "error": ...}`` for
    one that did not answer within ``timeout_s``).
    """
    try:
        handles = resolve_service(name, namespace)
    except ValueError:
        handles = []
    refs = [h.stats.remote(samples=True) for h in handles]
    ready, _ = ray.wait(refs, num_returns=len(refs), timeout=timeout_s) if refs else ([], [])
    replicas: list[dict[str, Any]] = []
    for ref in refs:
        if ref not in ready:  # restarting or overloaded: don't hold the logger up
            ray.cancel(ref)
            replicas.append({"available": False, "error": "timeout"})
            continue
        try:
            replicas.append({"available": True, **ray.get(ref)})
        except RayActorError as exc:
            replicas.append({"available": False, "error": type(exc).__name__})
    up = [r for r in replicas if r["available"]]
    rows = sum(r["rows"] for r in up)
    batches = sum(r["batches"] for r in up)
    clients: dict[str, dict[str, Any]] = {}  # a client may have reported to several replicas
    for r in up:
        for cid, c in r["clients"].items():
            if cid not in clients or c["calls"] >= clients[cid]["calls"]:
                clients[cid] = c
    reasons: dict[str, int] = {}
    for c in clients.values():
        for k, v in c["fallback_reasons"].items():
            reasons[k] = reasons.get(k, 0) + v
    for r in up:
        r.pop("clients")
    return {
        "name": name,
        "namespace": namespace,
        "num_replicas": len(replicas),
        "available_replicas": len(up),
        "calls": sum(r["calls"] for r in up),
        "rows": rows,
        "batches": batches,
        "errors": sum(r["errors"] for r in up),
        "mean_batch_size": rows / batches if batches else float("nan"),
        "queue_len": sum(r["queue_len"] for r in up),
        "max_queue_len": max((r["max_queue_len"] for r in up), default=0),
        "solve_ms": percentiles([x for r in up for x in r.pop("solve_samples")]),
        "latency_ms": percentiles([x for r in up for x in r.pop("latency_samples")]),
        "clients": {
            "count": len(clients),
            "calls": sum(c["calls"] for c in clients.values()),
            "fallbacks": sum(c["fallbacks"] for c in clients.values()),
            "fallback_reasons": reasons,
            "rtt_ms": percentiles([x for c in clients.values() for x in c["rtt_samples"]]),
        },
        "replicas": replicas,
    }


def service_metrics(name: str, namespace: str = "tte", prefix: str | None = None) -> dict[str, float]:
    """:func:`service_stats` flattened to ``{"service/<name>/<key>": float}`` for MLflow."""
    s = service_stats(name, namespace)
    prefix = f"service/{name}/" if prefix is None else prefix
    flat: dict[str, float] = {}
    for key in ("num_replicas", "available_replicas", "calls", "rows", "batches", "errors",
                "mean_batch_size", "queue_len", "max_queue_len"):
        flat[key] = float(s[key])
    for group in ("solve_ms", "latency_ms"):
        for k, v in s[group].items():
            flat[f"{group}_{k}"] = v
    c = s["clients"]
    flat["clients"] = float(c["count"])
    flat["client_calls"] = float(c["calls"])
    flat["fallbacks"] = float(c["fallbacks"])
    for k, v in c["rtt_ms"].items():
        flat[f"rtt_ms_{k}"] = v
    return {prefix + k: v for k, v in flat.items()}
