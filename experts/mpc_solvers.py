"""Solvers of the MPC problem (:mod:`tte.experts.mpc_problem`):

- :class:`RTISolver` (``solver="fast"``): real-time iteration, Gauss-Newton SQP steps on
  the condensed dense QP, its data built by a C function that CasADi generates and gcc
  compiles once into a cache dir (``$TTE_CACHE`` or ``~/.cache/tte/mpc``);
- :class:`IpoptSolver` (``solver="ipopt"``): the NLP solved to convergence by IPOPT.

Both map ``(initial guess w0, observation, warm?)`` to ``(plan w, u_0, predicted next obs)``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from tte.experts.mpc_problem import NX, MPCOptions, MPCProblem


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (qpOASES prints a licence banner on first use)."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # e.g. pytest capture without a real fd
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _cache_dir() -> Path:
    d = Path(os.environ.get("TTE_CACHE", Path.home() / ".cache" / "tte")) / "mpc"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _compiled(fn: ca.Function) -> ca.Function:
    """``fn`` as generated C compiled with gcc -O2 (cached by source hash); ``fn`` if no gcc."""
    with tempfile.TemporaryDirectory() as tmp:
        src_name = f"{fn.name()}.c"
        cg = ca.CodeGenerator(src_name, {"with_header": False})
        cg.add(fn)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
        finally:
            os.chdir(cwd)
        src = Path(tmp, src_name).read_bytes()
        lib = _cache_dir() / f"{fn.name()}_{hashlib.sha1(src).hexdigest()[:16]}.so"
        if not lib.exists():
            part = lib.with_suffix(f".{os.getpid()}.tmp")
            try:
                subprocess.run(
                    ["gcc", "-O2", "-shared", "-fPIC", "-o", str(part), str(Path(tmp, src_name))],
                    check=True, capture_output=True,
                )
            except (OSError, subprocess.CalledProcessError) as err:
                warnings.warn(f"MPC: gcc compile failed ({err}); using the interpreted function", stacklevel=2)
                return fn
            os.replace(part, lib)  # atomic: concurrent workers never load a half-written .so
    return ca.external(fn.name(), str(lib))


class RTISolver:
    """Gauss-Newton SQP steps on the condensed multiple-shooting QP (delta form).

    Per step: linearise the RK4 shooting map at the current plan (``A_k, B_k``, defects
    ``d_k``), eliminate the state deviations (``dz_{k+1} = A_k dz_k + B_k du_k + d_k``, full
    condensing as acados + qpOASES/DAQP) and solve the dense QP in ``[du, slacks]``
    (20 + 40 variables, 80 soft-constraint rows); ``iters`` steps per call.
    """

    def __init__(self, p: MPCProblem, o: MPCOptions) -> None:
        w, obs, n = p.w, p.obs, o.horizon
        hw = ca.hessian(p.f, w)[0]  # constant: the cost is quadratic in w
        if ca.depends_on(hw, ca.vertcat(w, obs)):
            raise RuntimeError("MPC cost Hessian is not constant")
        hw = ca.DM(ca.evalf(hw))
        grad = ca.gradient(p.f, w)
        z = [w[i[0] : i[-1] + 1] for i in p.iz]
        u = [w[int(i)] for i in p.iu]
        # v = [du_0..du_{N-1}, s_1..s_2N]; dw = T v + t
        nv = n + 2 * n
        gam = ca.SX(NX, n)  # d z_k / d du
        vec = p.z_of_obs(obs) - z[0]  # dz_0 (fixed by the initial state)
        t_rows, big_t_rows = [vec], [gam]
        for k in range(n):
            fk = p.step(z[k], u[k], float(p.dts[k]))
            a_k, b_k = ca.jacobian(fk, z[k]), ca.jacobian(fk, u[k])
            e_k = ca.SX(1, n)
            e_k[0, k] = 1
            gam = a_k @ gam + b_k @ e_k
            vec = a_k @ vec + fk - z[k + 1]
            t_rows.append(vec)
            big_t_rows.append(gam)
        rows_t, rows_tt = [], []
        for k in range(n + 1):
            rows_tt.append(ca.horzcat(big_t_rows[k], ca.SX(NX, 2 * n)))
            rows_t.append(t_rows[k])
            if k < n:
                e = ca.SX(1, nv)
                e[0, k] = 1
                rows_tt.append(e)
                rows_t.append(ca.SX(1, 1))
        rows_tt.append(ca.horzcat(ca.SX(2 * n, n), ca.SX.eye(2 * n)))
        rows_t.append(ca.SX(2 * n, 1))
        big_t, t = ca.vertcat(*rows_tt), ca.vertcat(*rows_t)
        hc = big_t.T @ hw @ big_t
        gc = big_t.T @ (hw @ t + grad)
        n_dyn = NX * n
        g_in = p.g[n_dyn:]
        j_in = ca.jacobian(g_in, w)
        ac = j_in @ big_t
        lba = p.lbg[n_dyn:] - g_in - j_in @ t
        iv = np.concatenate([p.iu, p.isb, p.ist])
        lbv = p.lbx[iv] - w[iv]
        ubv = ca.fmin(p.ubx[iv] - w[iv], 1e20)
        data = ca.Function("mpc_qp_data", [w, obs], [hc, gc, ac, lba, lbv, ubv, big_t, t])
        self.data = _compiled(data) if o.compile else data
        self.uba = np.full(g_in.shape[0], np.inf)
        qp_opts: dict[str, Any] = {"error_on_fail": True}
        if o.qp_solver == "qrqp":
            qp_opts.update(print_iter=False, print_header=False, print_info=False)
        elif o.qp_solver == "osqp":
            qp_opts.update(osqp={"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True})
        elif o.qp_solver == "qpoases":
            qp_opts.update(printLevel="none")
        with _quiet_stdout():
            self.qp = ca.conic("mpc_qp", o.qp_solver, {"h": hc.sparsity(), "a": ac.sparsity()}, qp_opts)
            self.iters = {True: o.rti_iters, False: o.cold_iters}
            self.fns = {k: self._unrolled(p, k) for k in sorted(set(self.iters.values()))}
            probe = np.array([0, 0, 0, 0, -1, 1, 0, 1.0])  # first solve prints the banner too
            self.fns[min(self.fns)](p.cold_guess(probe), probe)

    def _unrolled(self, p: MPCProblem, iters: int) -> ca.Function:
        W, OBS = ca.MX.sym("w", p.nw), ca.MX.sym("obs", 8)
        w = W
        for _ in range(iters):
            hc, gc, ac, lba, lbv, ubv, big_t, t = self.data(w, OBS)
            sol = self.qp(h=hc, g=gc, a=ac, lba=lba, uba=self.uba, lbx=lbv, ubx=ubv)
            w = w + big_t @ sol["x"] + t
        u0 = w[int(p.iu[0])]
        return ca.Function(f"mpc_rti{iters}", [W, OBS], [w, u0, p.predict(OBS, u0)])

    def __call__(self, w0: np.ndarray, obs: np.ndarray, warm: bool) -> tuple[np.ndarray, float, np.ndarray]:
        w, u0, nxt = self.fns[self.iters[warm]](w0, obs)
        return np.asarray(w).ravel(), float(u0), np.asarray(nxt).ravel()


class IpoptSolver:
    """The NLP solved to convergence by IPOPT."""

    def __init__(self, p: MPCProblem, o: MPCOptions) -> None:
        self.p = p
        nlp = {"x": p.w, "p": p.obs, "f": p.f, "g": p.g}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200}
        self.nlp = ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)

    def __call__(self, w0: np.ndarray, obs: np.ndarray, warm: bool) -> tuple[np.ndarray, float, np.ndarray]:
        p = self.p
        lbx, ubx = p.lbx.copy(), p.ubx.copy()
        lbx[:NX] = ubx[:NX] = obs[[0, 2, 1, 3]]
        sol = self.nlp(x0=w0, p=obs, lbx=lbx, ubx=ubx, lbg=p.lbg, ubg=p.ubg)
        if not self.nlp.stats()["success"]:
            raise RuntimeError(f"IPOPT: {self.nlp.stats()['return_status']}")
        w = np.asarray(sol["x"]).ravel()
        u0 = float(w[p.iu[0]])
        return w, u0, np.asarray(p.predict(obs, u0)).ravel()
