"""The MPC's optimal control problem in CasADi (paper, appendix A.1): settings, the
multiple-shooting NLP, the one-step prediction of the next observation, the shift of a
plan by one control period, and the LQR gain of the upright model (the fallback).

MPC state ``z = [x, theta, v, omega]``; the env's own nonlinear ODE, RK4 steps; decision
vector ``w = [z_0, u_0, ..., z_{N-1}, u_{N-1}, z_N, band slacks, angle slacks]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from tte.envs.constrained_cartpole import (
    DT,
    MAX_FORCE,
    THETA_LIMIT,
    CartPoleParams,
    predict_band_centre,
    predict_band_rate,
    rk4_step,
)

NX = 4  # z = [x, theta, v, omega]


@dataclass(frozen=True)
class MPCOptions:
    """MPC settings.  Units: s, m, rad; ``u`` is the normalised action (force / max_force)."""

    pole_half_length: float = 0.5  #: m, in the MODEL (0.3 for the mismatched expert)
    horizon: int = 20  #: number of shooting intervals N
    dt_mpc: float = 0.05  #: s, length of intervals 1..N-1 (interval 0 is the env's 0.02 s)
    max_force: float = MAX_FORCE  #: N for u = 1
    solver: str = "fast"  #: "fast" (RTI + QP) or "ipopt"
    qp_solver: str = "qpoases"  #: CasADi conic plugin used by "fast" (dense, condensed QP)
    rti_iters: int = 1  #: SQP steps per warm-started solve ("fast")
    cold_iters: int = 5  #: SQP steps per cold-started solve ("fast")
    compile: bool = True  #: generate + gcc-compile the QP data function ("fast")
    q_x: float = 10.0  #: weight on (x - c_k)^2
    q_theta: float = 50.0  #: weight on theta^2
    q_v: float = 1.0  #: weight on (v - c_dot_k)^2
    q_omega: float = 1.0  #: weight on omega^2
    r_u: float = 0.1  #: weight on u^2
    terminal_factor: float = 5.0  #: terminal weight = factor * stage weight
    slack_l1: float = 1e3  #: linear slack penalty (exact penalty)
    slack_l2: float = 1e4  #: quadratic slack penalty
    band_margin: float = 0.05  #: m, band tightening (capped at width / 4)
    theta_max: float = 0.8 * THETA_LIMIT  #: rad, soft angle limit in the horizon
    warm_tol: float = 0.05  #: max |obs_state - predicted| for a warm start
    plan_cache: int = 64  #: plans kept for warm starts (several envs / batch rows)


class MPCProblem:
    """The multiple-shooting NLP ``min f(w, obs) s.t. lbg <= g(w, obs) <= ubg, lbx <= w <= ubx``."""

    def __init__(self, o: MPCOptions) -> None:
        self.o = o
        n = o.horizon
        self.params = CartPoleParams(half_length=o.pole_half_length)
        self.dts = np.array([DT] + [o.dt_mpc] * (n - 1))
        self.times = np.concatenate([[0.0], np.cumsum(self.dts)])  # node times, s
        # layout: [z_0, u_0, z_1, u_1, ..., z_{N-1}, u_{N-1}, z_N, sb_1..sb_N, st_1..st_N]
        self.nzu = (NX + 1) * n + NX
        self.nw = self.nzu + 2 * n
        self.iz = [np.arange(k * (NX + 1), k * (NX + 1) + NX) for k in range(n + 1)]
        self.iu = np.array([k * (NX + 1) + NX for k in range(n)])
        self.isb = self.nzu + np.arange(n)
        self.ist = self.nzu + n + np.arange(n)

        w = ca.SX.sym("w", self.nw)
        obs = ca.SX.sym("obs", 8)
        z = [w[i[0] : i[-1] + 1] for i in self.iz]
        u = [w[int(i)] for i in self.iu]
        sb = [w[int(i)] for i in self.isb]
        st = [w[int(i)] for i in self.ist]
        c0 = (obs[4] + obs[5]) / 2
        width = obs[5] - obs[4]
        cdot0 = obs[6]
        speed = ca.fmax(obs[7], 1e-6)
        margin = ca.fmin(o.band_margin, width / 4)

        q = np.array([o.q_x, o.q_theta, o.q_v, o.q_omega])
        f = 0
        g = []
        for k in range(n + 1):
            tk = float(self.times[k])
            ck = predict_band_centre(c0, cdot0, speed, tk)
            cdk = predict_band_rate(c0, cdot0, speed, tk)
            err = z[k] - ca.vertcat(ck, 0, cdk, 0)
            wk = o.terminal_factor if k == n else 1.0
            f += wk * ca.sum1(q * err**2)
            if k < n:
                f += o.r_u * u[k] ** 2
                g.append(z[k + 1] - self.step(z[k], u[k], float(self.dts[k])))
        for k in range(1, n + 1):
            ck = predict_band_centre(c0, cdot0, speed, float(self.times[k]))
            lo, up = ck - width / 2 + margin, ck + width / 2 - margin
            s_b, s_t = sb[k - 1], st[k - 1]
            g += [z[k][0] + s_b - lo, up - z[k][0] + s_b, z[k][1] + s_t + o.theta_max, o.theta_max - z[k][1] + s_t]
            f += o.slack_l1 * (s_b + s_t) + o.slack_l2 * (s_b**2 + s_t**2)
        self.w, self.obs, self.f, self.g = w, obs, f, ca.vertcat(*g)
        n_dyn = NX * n
        self.lbg = np.zeros(self.g.shape[0])
        self.ubg = np.concatenate([np.zeros(n_dyn), np.full(self.g.shape[0] - n_dyn, np.inf)])
        self.lbx = np.full(self.nw, -np.inf)
        self.ubx = np.full(self.nw, np.inf)
        self.lbx[self.iu], self.ubx[self.iu] = -1.0, 1.0
        self.lbx[self.nzu :] = 0.0

        # one-step prediction of the next observation (env ordering, env dt)
        u0 = ca.SX.sym("u0")
        z0 = self.z_of_obs(obs)
        z1 = self.step(z0, u0, DT)
        c1 = predict_band_centre(c0, cdot0, speed, DT)
        cd1 = predict_band_rate(c0, cdot0, speed, DT)
        nxt = ca.vertcat(z1[0], z1[2], z1[1], z1[3], c1 - width / 2, c1 + width / 2, cd1, obs[7])
        self.predict = ca.Function("mpc_predict", [obs, u0], [nxt])

        # shift matrices: plan at node times T -> plan at T + DT (linear interp. / ZOH)
        t_new = np.minimum(self.times + DT, self.times[-1])
        mz = np.zeros((n + 1, n + 1))
        for k, tn in enumerate(t_new):
            j = min(int(np.searchsorted(self.times, tn, side="right")) - 1, n - 1)
            a = (tn - self.times[j]) / (self.times[j + 1] - self.times[j])
            mz[k, j], mz[k, j + 1] = 1 - a, a
        mu = np.zeros((n, n))
        for k in range(n):
            j = min(int(np.searchsorted(self.times, self.times[k] + DT + 1e-12, side="right")) - 1, n - 1)
            mu[k, j] = 1.0
        self.mz, self.mu = mz, mu

    def step(self, z: Any, u: Any, dt: float) -> Any:
        """RK4 step of the model in MPC ordering ``[x, theta, v, omega]``."""
        s = ca.vertcat(z[0], z[2], z[1], z[3])
        s1 = rk4_step(s, u * self.o.max_force, dt, self.params)
        return ca.vertcat(s1[0], s1[2], s1[1], s1[3])

    @staticmethod
    def z_of_obs(obs: Any) -> Any:
        return ca.vertcat(obs[0], obs[2], obs[1], obs[3])

    def cold_guess(self, obs: np.ndarray) -> np.ndarray:
        w = np.zeros(self.nw)
        z0 = obs[[0, 2, 1, 3]]
        for i in self.iz:
            w[i] = z0
        return w

    def shift(self, w: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nw)
        zs = w[np.stack(self.iz)]  # (N+1, 4)
        out[np.stack(self.iz)] = self.mz @ zs
        out[self.iu] = self.mu @ w[self.iu]
        return out


def lqr_gain(p: MPCProblem) -> np.ndarray:
    """Discrete LQR gain ``K`` (u = -K z) of the model linearised upright at the env's dt."""
    z, u = ca.SX.sym("z", NX), ca.SX.sym("u")
    z1 = p.step(z, u, DT)
    jac = ca.Function("lin", [z, u], [ca.jacobian(z1, z), ca.jacobian(z1, u)])
    a, b = (np.asarray(m) for m in jac(np.zeros(NX), 0.0))
    q = np.diag([1.0, 10.0, 1.0, 1.0])
    r = np.array([[1.0]])
    s = q.copy()
    for _ in range(5000):  # Riccati iteration to convergence
        k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
        s_new = q + a.T @ s @ (a - b @ k)
        if np.max(np.abs(s_new - s)) < 1e-10:
            break
        s = s_new
    return np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)
