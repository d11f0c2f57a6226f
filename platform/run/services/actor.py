"""The expert service actor: one expert behind a request queue, concurrent requests
answered by one ``act_batch`` (:class:`ExpertService`), with its latency and batch counters.

Units: every ``*_ms`` value is milliseconds; ``*_s`` arguments are seconds.
"""

from __future__ import annotations

import asyncio
import os
import time
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import ray

from tte.experts import act_batch as _expert_act_batch

SAMPLE_WINDOW = 4096  # latency samples kept per replica (a ring buffer)


def percentiles(samples: Sequence[float]) -> dict[str, float]:
    """``{"mean", "p50", "p90", "p99", "max"}`` of ``samples`` (NaN for none)."""
    if len(samples) == 0:
        return {k: float("nan") for k in ("mean", "p50", "p90", "p99", "max")}
    a = np.asarray(samples, dtype=np.float64)
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {"mean": float(a.mean()), "p50": float(p50), "p90": float(p90),
            "p99": float(p99), "max": float(a.max())}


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
        self._solve_ms: deque[float] = deque(maxlen=SAMPLE_WINDOW)  # per expert invocation
        self._latency_ms: deque[float] = deque(maxlen=SAMPLE_WINDOW)  # per request, queue incl.
        self._batch_sizes: deque[int] = deque(maxlen=SAMPLE_WINDOW)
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
