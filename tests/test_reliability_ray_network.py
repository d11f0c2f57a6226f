"""The local Ray of a sweep is one machine's: no listener of it binds a non-loopback
address; its start line says how to get the dashboard's token. A cluster keeps token
authentication on, and its README says so."""

from __future__ import annotations

import ipaddress
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
CLUSTER = REPO / "platform" / "cluster"

# In a subprocess, so its Ray never meets the session's: start the sweep's local Ray (with the
# dashboard), use a task and an actor (workers), then list the TCP listeners of every
# process it started, from /proc.
SCRIPT = r"""
import json, os, time
import ray
from tte.platform.run.ray_init import init_ray

init_ray(dashboard=True, num_cpus=1)
ray.get(ray.remote(lambda: os.getpid()).remote())
actor = ray.remote(type("Echo", (), {"pid": lambda self: os.getpid()})).remote()
ray.get(actor.pid.remote())
time.sleep(3)  # the agents bind their ports a little after start

def children():
    kids = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            kids.setdefault(ppid, []).append(int(d))
    tree, todo = set(), [os.getpid()]
    while todo:
        pid = todo.pop()
        tree.add(pid)
        todo += kids.get(pid, [])
    return tree

def sockets(pid):
    out = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
            if link.startswith("socket:["):
                out.add(link[8:-1])
    except OSError:
        pass
    return out

owner = {inode: pid for pid in children() for inode in sockets(pid)}
found = []
for table in ("tcp", "tcp6"):
    for line in open(f"/proc/net/{table}").read().splitlines()[1:]:
        cols = line.split()
        local, state, inode = cols[1], cols[3], cols[9]
        if state == "0A" and inode in owner:  # LISTEN
            pid = owner[inode]
            found.append([table, local, open(f"/proc/{pid}/comm").read().strip()])
print(json.dumps(found))
ray.shutdown()
"""


def address(table: str, local: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """The address of a /proc/net/tcp{,6} ``local_address`` (little-endian 32-bit words)."""
    hexaddr = local.split(":")[0]
    raw = b"".join(bytes.fromhex(hexaddr[i:i + 8])[::-1] for i in range(0, len(hexaddr), 8))
    return ipaddress.ip_address(raw)


def is_loopback(ip: ipaddress.IPv4Address | ipaddress.IPv6Address) -> bool:
    mapped = getattr(ip, "ipv4_mapped", None)
    return (mapped or ip).is_loopback


def test_proc_addresses_decode():
    assert str(address("tcp", "0100007F:1F90")) == "127.0.0.1"
    assert not is_loopback(address("tcp", "00000000:1F90"))  # 0.0.0.0
    assert is_loopback(address("tcp6", "0000000000000000FFFF00000100007F:1F90"))  # ::ffff:127.0.0.1
    assert is_loopback(address("tcp6", "00000000000000000000000001000000:1F90"))  # ::1
    assert not is_loopback(address("tcp6", "00000000000000000000000000000000:1F90"))  # ::


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="lists listeners from Linux's /proc")
def test_the_local_ray_listens_on_loopback_only():
    res = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = res.stdout.strip().splitlines()
    listeners = json.loads(lines[-1])
    programs = {comm for _, _, comm in listeners}
    assert {"gcs_server", "raylet"} <= programs and len(listeners) >= 6, listeners
    exposed = [(comm, str(address(t, local))) for t, local, comm in listeners
               if not is_loopback(address(t, local))]
    assert exposed == []
    (start,) = [ln for ln in lines if ln.startswith("[tte] Ray dashboard:")]
    assert start.startswith("[tte] Ray dashboard: http://127.0.0.1:")
    assert "`ray get-auth-token`" in start


def test_a_cluster_keeps_token_authentication_and_says_how_to_get_the_token():
    ray_up = yaml.safe_load((CLUSTER / "ray-cluster.yaml").read_text())
    assert ray_up["auth_mode"] == "token"
    job = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())
    assert job["spec"]["rayClusterSpec"]["authOptions"] == {"mode": "token"}
    for readme in (CLUSTER / "README.md", REPO / "README.md"):
        text = readme.read_text()
        assert "ray get-auth-token" in text and "token authentication" in text, readme
