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
"""

from __future__ import annotations

import asyncio
import os
import time
import uuid
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import ray
from ray.exceptions import GetTimeoutError, RayActorError

from tte.experts import ExpertFactory, ExpertUnavailable
from tte.experts import act_batch as _expert_act_batch

_WINDOW = 4096  # latency samples kept per replica (a ring buffer)
_CLIENT_WINDOW = 256  # round-trip samples a client reports
# Handles held by the process that started a service: Ray ends a non-detached actor, even
# a named one, when the last handle to it goes out of scope.
_KEEP_ALIVE: dict[tuple[str, str], list[Any]] = {}


def replica_name(name: str, index: int) -> str:
    """The actor name of replica ``index`` of service ``name``."""
    return name if index == 0 else f"{name}#{index}"


def percentiles(samples: Sequence[float]) -> dict[str, float]:
    """``{"mean", "p50", "p90", "p99", "max"}`` of ``samples`` (NaN for none)."""
    if len(samples) == 0:
        return {k: float("nan") for k in ("mean", "p50", "p90", "p99", "max")}
    a = np.asarray(samples, dtype=np.float64)
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {"mean": float(a.mean()), "p50": float(p50), "p90": float(p90),
            "p99": float(p99), "max": float(a.max())}


# --------------------------------------------------------------------------- service


@dataclass
class _Request:
    obs: np.ndarray  # [n, obs_dim]
    single: bool  # act(obs) (answer row 0) rather than act_batch
    fut: asyncio.Future
    t_arrival: float


@ray.remote
class ExpertService:
    """One expert behind a request queue; concurrent requests become one ``act_batch``.

    An async actor: every ``act``/``act_batch`` call enqueues its rows and awaits its
    answer; one flusher coroutine takes up to ``max_batch_size`` queued rows and runs the
    expert on them in a single worker thread, so the event loop keeps accepting requests
    while it solves (requests that arrive during a solve form the next batch).  Before a
    flush it waits up to ``max_wait_s`` for more rows, but only under concurrency (more
    than one request queued now or in the previous batch), so a lone sequential client
    pays no wait (asyncio's timers have ~1 ms resolution).  With ``batching=False``
    requests are served one at a time (``act`` for ``act`` calls).  An exception raised by
    the expert fails the requests of its batch only.
    """

    def __init__(self, factory: Callable[[], Any], *, name: str = "expert",
                 batching: bool = True, max_batch_size: int = 64,
                 max_wait_s: float = 0.0005) -> None:
        self._expert = factory()
        self._service_name = name
        self._batching = bool(batching)
        self._max_batch = max(1, int(max_batch_size)) if batching else 1
        self._max_wait_s = float(max_wait_s)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="expert")
        self._queue: deque[_Request] = deque()
        self._queued_rows = 0
        self._last_requests = 0  # requests in the previous batch
        self._wake: asyncio.Event | None = None
        self._flusher: asyncio.Task | None = None
        self._started = time.time()
        with warnings.catch_warnings():  # Ray warns about its own use of a deprecated field
            warnings.simplefilter("ignore")
            self._restarted = bool(ray.get_runtime_context().was_current_actor_reconstructed)
        self._calls = 0  # requests answered (act or act_batch calls)
        self._rows = 0  # observations answered
        self._batches = 0  # expert invocations
        self._errors = 0
        self._max_queue = 0
        self._solve_ms: deque[float] = deque(maxlen=_WINDOW)  # per expert invocation
        self._latency_ms: deque[float] = deque(maxlen=_WINDOW)  # per request, queue incl.
        self._batch_sizes: deque[int] = deque(maxlen=_WINDOW)
        self._clients: dict[str, dict[str, Any]] = {}

    # ---- requests
    async def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``[act_dim]`` for one observation ``[obs_dim]``."""
        return await self._submit(np.asarray(obs)[None], single=True)

    async def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[N, act_dim]`` for observations ``[N, obs_dim]``."""
        return await self._submit(np.asarray(obs), single=False)

    async def _submit(self, obs: np.ndarray, single: bool) -> np.ndarray:
        loop = asyncio.get_running_loop()
        if self._flusher is None:  # the event loop only exists once requests arrive
            self._wake = asyncio.Event()
            self._flusher = loop.create_task(self._flush_loop())
        req = _Request(obs, single, loop.create_future(), time.perf_counter())
        self._queue.append(req)
        self._queued_rows += len(obs)
        self._max_queue = max(self._max_queue, len(self._queue))
        self._wake.set()
        return await req.fut

    async def _flush_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            if not self._queue:
                self._wake.clear()
                await self._wake.wait()
            if (self._batching and self._queued_rows < self._max_batch
                    and (len(self._queue) > 1 or self._last_requests > 1)):
                await asyncio.sleep(self._max_wait_s)  # let concurrent requests join
            batch = self._take()
            self._last_requests = len(batch)
            if not batch:  # all cancelled
                continue
            try:
                await self._run(loop, batch)
            except Exception as exc:  # never let the flusher die: fail this batch only
                self._errors += 1
                for r in batch:
                    if not r.fut.done():
                        r.fut.set_exception(exc)

    def _take(self) -> list[_Request]:
        """Pop queued requests (at least one) up to ``max_batch_size`` rows."""
        batch: list[_Request] = []
        rows = 0
        while self._queue:
            req = self._queue[0]
            if batch and rows + len(req.obs) > self._max_batch:
                break
            self._queue.popleft()
            self._queued_rows -= len(req.obs)
            if req.fut.done():  # cancelled by a client that timed out
                continue
            batch.append(req)
            rows += len(req.obs)
        return batch

    async def _run(self, loop: asyncio.AbstractEventLoop, batch: list[_Request]) -> None:
        groups = [batch]
        if len({r.obs.shape[1:] for r in batch}) > 1:  # mixed shapes: one expert call each
            groups = [[r] for r in batch]
        for group in groups:
            t0 = time.perf_counter()
            try:
                if len(group) == 1 and group[0].single and not self._batching:
                    out = await loop.run_in_executor(self._executor, self._act_one,
                                                     group[0].obs[0])
                    out = out[None]
                else:
                    obs = np.concatenate([r.obs for r in group])
                    out = await loop.run_in_executor(self._executor, _expert_act_batch,
                                                     self._expert, obs)
            except Exception as exc:  # the expert failed: every request of the batch sees it
                self._errors += 1
                for r in group:
                    if not r.fut.done():
                        r.fut.set_exception(exc)
                continue
            t1 = time.perf_counter()
            n_rows = sum(len(r.obs) for r in group)
            if len(out) != n_rows:
                raise ValueError(f"expert returned {len(out)} actions for {n_rows} observations")
            self._solve_ms.append((t1 - t0) * 1e3)
            self._batches += 1
            self._batch_sizes.append(len(out))
            i = 0
            for r in group:
                n = len(r.obs)
                ans = out[i] if r.single else out[i:i + n]
                i += n
                self._calls += 1
                self._rows += n
                self._latency_ms.append((t1 - r.t_arrival) * 1e3)
                if not r.fut.done():
                    r.fut.set_result(ans)

    def _act_one(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self._expert.act(obs), dtype=np.float32)

    # ---- bookkeeping
    def ready(self) -> bool:
        """True once the expert is built (the constructor has run)."""
        return True

    def report(self, client_id: str, stats: dict[str, Any]) -> None:
        """A client's cumulative counters (fire-and-forget from :class:`ExpertClient`)."""
        self._clients[client_id] = stats

    def stats(self, samples: bool = False) -> dict[str, Any]:
        """Counters since the last (re)start; ``samples=True`` adds the raw windows."""
        ctx = ray.get_runtime_context()
        batch_sizes = list(self._batch_sizes)
        out = {
            "name": self._service_name,
            "actor_id": ctx.get_actor_id(),
            "node_id": ctx.get_node_id(),
            "pid": os.getpid(),
            "expert": getattr(self._expert, "name", type(self._expert).__name__),
            "batching": self._batching,
            "max_batch_size": self._max_batch,
            "max_wait_s": self._max_wait_s,
            "restarted": self._restarted,
            "uptime_s": time.time() - self._started,
            "calls": self._calls,
            "rows": self._rows,
            "batches": self._batches,
            "errors": self._errors,
            "mean_batch_size": self._rows / self._batches if self._batches else float("nan"),
            "queue_len": len(self._queue),
            "queue_rows": self._queued_rows,
            "max_queue_len": self._max_queue,
            "solve_ms": percentiles(self._solve_ms),
            "latency_ms": percentiles(self._latency_ms),
            "batch_size": percentiles(batch_sizes),
            "clients": dict(self._clients),
        }
        if samples:
            out["solve_samples"] = list(self._solve_ms)
            out["latency_samples"] = list(self._latency_ms)
        return out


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


# --------------------------------------------------------------------------- client


class ExpertClient:
    """The expert protocol, answered by a named service (resolved lazily, in this process).

    Every failure raises :class:`ExpertUnavailable` (and is counted by reason): no answer
    within ``timeout_s`` (``"timeout"``), a dead or restarting replica (``"unavailable"``),
    no such service (``"missing"``).  After a failure the handles are dropped (re-resolved
    on the next call) and, for ``retry_after_s``, calls fail at once (``"backoff"``) rather
    than each waiting ``timeout_s`` on a restarting service.  Replicas are used round-robin;
    ``act_batch`` splits its rows over the replicas of a pool.
    """

    def __init__(self, service: str, *, namespace: str = "tte", timeout_s: float = 1.0,
                 retry_after_s: float = 0.25, report_interval_s: float = 5.0) -> None:
        self.name = service
        self.namespace = namespace
        self.timeout_s = float(timeout_s)
        self.retry_after_s = float(retry_after_s)
        self.report_interval_s = float(report_interval_s)
        self.client_id = f"{uuid.uuid4().hex[:12]}-{os.getpid()}"
        self._handles: list[Any] | None = None
        self._next = 0
        self._blocked_until = 0.0
        self._last_report = time.perf_counter()
        self.calls = 0  # attempted act/act_batch calls
        self.fallbacks = 0  # of which raised ExpertUnavailable
        self.fallback_reasons: dict[str, int] = {}
        self._rtt_ms: deque[float] = deque(maxlen=_WINDOW)

    # ---- expert protocol
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``[act_dim]`` for one observation ``[obs_dim]``."""
        return self._call("act", np.asarray(obs))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[N, act_dim]`` for observations ``[N, obs_dim]`` (split over replicas)."""
        return self._call("act_batch", np.asarray(obs))

    def reset(self) -> None:
        """Nothing per-episode lives in the client."""

    # ---- internals
    def _fail(self, reason: str, msg: str, service_down: bool = True) -> ExpertUnavailable:
        self.fallbacks += 1
        self.fallback_reasons[reason] = self.fallback_reasons.get(reason, 0) + 1
        if service_down:  # re-resolve on the next call, after the back-off
            self._handles = None
            self._blocked_until = time.perf_counter() + self.retry_after_s
        return ExpertUnavailable(f"expert service {self.name!r} ({self.namespace}): {msg}")

    def _call(self, method: str, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        t0 = time.perf_counter()
        if t0 < self._blocked_until:
            raise self._fail("backoff", "backing off after a failure", service_down=False)
        if self._handles is None:
            if not ray.is_initialized():
                raise RuntimeError("ExpertClient needs Ray initialised in this process")
            try:
                self._handles = resolve_service(self.name, self.namespace)
            except ValueError:
                raise self._fail("missing", "no such actor") from None
            self._next = int.from_bytes(os.urandom(2), "little") % len(self._handles)
        handles = self._handles
        if method == "act_batch" and len(handles) > 1 and len(obs) > 1:
            chunks = np.array_split(obs, min(len(handles), len(obs)))
            refs = [self._pick(handles).act_batch.remote(c) for c in chunks]
        else:
            refs = [getattr(self._pick(handles), method).remote(obs)]
        try:
            outs = ray.get(refs, timeout=self.timeout_s)
        except GetTimeoutError:
            for ref in refs:
                try:
                    ray.cancel(ref)  # don't let a stale request cost a solve later
                except Exception:  # noqa: BLE001 - best effort
                    pass
            raise self._fail("timeout", f"no answer within {self.timeout_s} s") from None
        except RayActorError as exc:
            raise self._fail("unavailable", type(exc).__name__) from None
        except ExpertUnavailable as exc:  # the hosted expert itself gave up
            raise self._fail("expert", str(exc), service_down=False) from None
        out = outs[0] if len(outs) == 1 else np.concatenate(outs)
        t1 = time.perf_counter()
        self._rtt_ms.append((t1 - t0) * 1e3)
        if t1 - self._last_report >= self.report_interval_s:
            self.report()
        return out

    def _pick(self, handles: list[Any]) -> Any:
        h = handles[self._next % len(handles)]
        self._next += 1
        return h

    def stats(self) -> dict[str, Any]:
        """Cumulative counters of this client and its recent round trips (ms)."""
        return {"client_id": self.client_id, "pid": os.getpid(), "calls": self.calls,
                "fallbacks": self.fallbacks, "fallback_reasons": dict(self.fallback_reasons),
                "rtt_ms": percentiles(self._rtt_ms),
                "rtt_samples": list(self._rtt_ms)[-_CLIENT_WINDOW:]}

    def report(self) -> None:
        """Send :meth:`stats` to the service now (fire-and-forget; the sweep logs it)."""
        self._last_report = time.perf_counter()
        if self._handles is None:
            return
        stats = self.stats()
        for h in self._handles:
            try:
                h.report.remote(self.client_id, stats)
            except Exception:  # noqa: BLE001 - reporting must never fail a call
                pass

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_handles"] = None  # handles are resolved in the process that uses them
        return state


@dataclass(frozen=True)
class ServiceExpertFactory:
    """Picklable ``() -> ExpertClient``: pass it as ``expert=`` to ``build_config``."""

    name: str
    namespace: str = "tte"
    timeout_s: float = 1.0
    retry_after_s: float = 0.25
    report_interval_s: float = 5.0

    def __call__(self) -> ExpertClient:
        return ExpertClient(self.name, namespace=self.namespace, timeout_s=self.timeout_s,
                            retry_after_s=self.retry_after_s,
                            report_interval_s=self.report_interval_s)
