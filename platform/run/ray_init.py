"""Ray for a sweep: connect to ``RAY_ADDRESS`` or start a local instance (dashboard on
http://127.0.0.1:8265), and start the sweep's expensive experts as shared services.

The local instance is one machine's: every listener of it (GCS, raylets, workers, the
dashboard and its agents, the runtime-env agent) binds 127.0.0.1 only.  Ray's token
authentication stays on (Ray's default): its dashboard asks for the token, which
``ray get-auth-token`` prints.  A cluster (``RAY_ADDRESS``) keeps its own addresses and
token (``platform/cluster/README.md``).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from typing import Any

import ray

from tte.sweeps.spec import SweepSpec


class RayStartError(RuntimeError):
    """The local Ray did not start; ``str(err)`` is one line meant for the user."""


START_ATTEMPTS = 3  # Ray gives its raylet 30 s to register, which a busy machine can miss
RETRY_WAIT_S = 10.0


def init_ray(dashboard: bool = True, num_cpus: int | None = None) -> bool:
    """Connect to ``RAY_ADDRESS`` or start a local Ray; True if this call started it.

    A local start that fails (on a busy machine Ray's node can miss its 30 s to register)
    is tried again, :data:`START_ATTEMPTS` times in all; then :class:`RayStartError`."""
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS")
    if address:
        ctx = ray.init(address=address, log_to_driver=True)
        print(f"[tte] connected to Ray cluster at {address}", flush=True)
    else:
        # "local": always a new instance; None would join any `ray start` cluster found here
        kwargs: dict[str, Any] = {"address": "local", "_node_ip_address": LOOPBACK,
                                  **({"num_cpus": num_cpus} if num_cpus else {})}
        if dashboard:  # no port given: Ray takes 8265 or, if taken (another sweep), the next free
            kwargs.update(include_dashboard=True, dashboard_host=LOOPBACK)
        else:
            kwargs["include_dashboard"] = False
        ctx = _start_local(kwargs)
    url = getattr(ctx, "dashboard_url", None)
    if url:
        token = " (it asks for Ray's token: `ray get-auth-token` prints it)" \
            if _token_auth() else ""
        print(f"[tte] Ray dashboard: http://{url}{token}", flush=True)
    return True


LOOPBACK = "127.0.0.1"


def _start_local(kwargs: dict[str, Any]) -> Any:
    """``ray.init(**kwargs)`` for a local instance, tried again where it fails to start."""
    import psutil  # Ray's own copy (its thirdparty_files, on sys.path once ray is imported)

    for attempt in range(1, START_ATTEMPTS + 1):
        before = {p.pid for p in psutil.Process().children(recursive=True)}
        try:
            with loopback_only():
                return ray.init(**kwargs)
        except Exception as exc:  # noqa: BLE001 - Ray raises a bare Exception on a start timeout
            ray.shutdown()
            _kill_children_but(before)  # the GCS and raylet this attempt left running
            why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            if attempt == START_ATTEMPTS:
                raise RayStartError(
                    f"the local Ray did not start in {START_ATTEMPTS} tries ({why}); the "
                    "machine may be busy: run the same command again (a sweep continues "
                    "with --resume-or-start)") from exc
            print(f"[tte] the local Ray did not start ({why}): trying again in "
                  f"{RETRY_WAIT_S:g} s", flush=True)
            time.sleep(RETRY_WAIT_S)
    raise AssertionError("unreachable")


def _kill_children_but(keep: set[int]) -> None:
    """Kill this process's descendants whose pid is not in ``keep``, and reap them."""
    import psutil

    new = [p for p in psutil.Process().children(recursive=True) if p.pid not in keep]
    for p in new:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    psutil.wait_procs(new, timeout=5)


@contextlib.contextmanager
def loopback_only() -> Iterator[None]:
    """While a local Ray starts, its node address is 127.0.0.1.

    Ray turns a loopback ``_node_ip_address`` into the machine's public address, and its
    processes bind that, ``0.0.0.0`` or ``*``, except where Ray runs without clusters (macOS,
    Windows): there it keeps loopback.  This sets Ray's (private) switch for that, only
    while ``ray.init`` starts the node; tested by ``tests/test_reliability_ray_network.py``.
    """
    from ray._private import ray_constants

    saved = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved


def _token_auth() -> bool:
    """Ray's token authentication is on (its default); True if Ray cannot say."""
    try:
        from ray._private.authentication.authentication_utils import is_token_auth_enabled

        return bool(is_token_auth_enabled())
    except Exception:  # noqa: BLE001 - a hint only
        return True


def start_services(spec: SweepSpec) -> list[str]:
    """Start the sweep's expensive experts as shared services; returns their names."""
    names = spec.service_expert_names()
    if not names:
        return []
    from tte.experts import ExpertFactory
    from tte.platform.run.services import start_service

    for name in names:
        t0 = time.perf_counter()
        start_service(name, ExpertFactory(name), num_replicas=spec.service_replicas,
                      namespace="tte", num_cpus=spec.service_num_cpus)
        print(f"[tte] expert service {name!r} up ({spec.service_replicas} replica(s), "
              f"{time.perf_counter() - t0:.1f}s)", flush=True)
    return names
