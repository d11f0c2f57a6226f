"""Ray for a sweep: connect to ``RAY_ADDRESS`` or start a local instance (dashboard on
http://127.0.0.1:8265), and start the sweep's expensive experts as shared services.
"""

from __future__ import annotations

import os
import time
from typing import Any

import ray

from tte.sweeps.spec import SweepSpec


def init_ray(dashboard: bool = True, num_cpus: int | None = None) -> bool:
    """Connect to ``RAY_ADDRESS`` or start a local Ray; True if this call started it."""
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS")
    if address:
        ctx = ray.init(address=address, log_to_driver=True)
        print(f"[tte] connected to Ray cluster at {address}", flush=True)
    else:
        # "local": always a new instance; None would join any `ray start` cluster found here
        kwargs: dict[str, Any] = {"address": "local", **({"num_cpus": num_cpus} if num_cpus else {})}
        if dashboard:  # no port given: Ray takes 8265 or, if taken (another sweep), the next free
            kwargs.update(include_dashboard=True, dashboard_host="127.0.0.1")
        else:
            kwargs["include_dashboard"] = False
        ctx = ray.init(**kwargs)
    url = getattr(ctx, "dashboard_url", None)
    if url:
        print(f"[tte] Ray dashboard: http://{url}", flush=True)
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
