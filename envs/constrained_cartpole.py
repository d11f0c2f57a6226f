"""Cart-pole inside a moving sinusoidal band (paper, appendix A.1 and Fig. 5).

Physics are gymnasium's ``CartPole-v1`` (gravity 9.8 m/s^2, cart 1.0 kg, pole 0.1 kg,
pole *half*-length 0.5 m, same equations of motion), integrated with one RK4 step of
``dt = 0.02 s``.  The ODE :func:`cartpole_ode` is a pure function that works on numpy
arrays and on CasADi symbols; the MPC expert (:mod:`tte.experts.mpc`) uses the very same one.

Action: ``Box(-1, 1, (1,))``, scaled by ``max_force`` (10 N, as gymnasium) to a force in N.

Band: ``c(t) = amplitude * sin(speed * t + phase)``, ``lower = c - width/2``,
``upper = c + width/2`` (metres, ``t`` in seconds from reset, ``speed`` in rad/s).
``(speed, amplitude, width)`` is drawn at each reset from the configurations that the
nominal MPC solves (``envs/data/cartpole_band_configs.json``, made by
``python -m tte.envs.band_configs``); the phase is uniform in [0, 2 pi) and the cart
starts at the band centre (plus gymnasium's small uniform +-0.05 noise on all four states).

Observation (float32, 8): ``[x, x_dot, theta, theta_dot, lower, upper, c_dot, speed]``
(m, m/s, rad, rad/s, m, m, m/s, rad/s).  ``c_dot`` is the rate of change of both bounds.
From it the band's future is exact: ``c(t+tau) = c cos(speed tau) + c_dot/speed sin(speed tau)``
with ``c = (lower + upper) / 2`` (see :func:`predict_band_centre`).

Reward +1 per step; terminated when ``|theta| > 12 deg`` or ``x`` leaves ``[lower, upper]``;
the registered id ``tte/ConstrainedCartPole-v0`` truncates at 500 steps (10 s).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

DT = 0.02  #: s, control period and integration step
MAX_FORCE = 10.0  #: N, force for action = +-1
THETA_LIMIT = 12 * 2 * math.pi / 360  #: rad, as gymnasium's CartPole
CONFIGS_FILE = "cartpole_band_configs.json"


@dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters (SI units).  ``half_length`` is half the pole length."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    half_length: float = 0.5


@dataclass(frozen=True)
class BandConfig:
    """One band: angular frequency ``speed`` (rad/s), ``amplitude`` (m), ``width`` (m)."""

    speed: float
    amplitude: float
    width: float


def _lib(x: Any) -> Any:
    """``casadi`` for CasADi values, else ``numpy`` (so the ODE is written once)."""
    if type(x).__module__.startswith("casadi"):
        import casadi

        return casadi
    return np


def cartpole_ode(state: Any, force: Any, params: CartPoleParams = CartPoleParams()) -> Any:
    """Time derivative of ``state = [x, x_dot, theta, theta_dot]`` under ``force`` (N).

    gymnasium's CartPole equations (Florian 2007 with its sign conventions).  Works on a
    numpy array of shape ``(4,)`` (returns an array) or a CasADi ``SX``/``MX`` column
    (returns a CasADi column).
    """
    lib = _lib(state)
    _, x_dot, theta, theta_dot = state[0], state[1], state[2], state[3]
    total_mass = params.masscart + params.masspole
    polemass_length = params.masspole * params.half_length
    sin_t, cos_t = lib.sin(theta), lib.cos(theta)
    temp = (force + polemass_length * theta_dot**2 * sin_t) / total_mass
    theta_acc = (params.gravity * sin_t - cos_t * temp) / (
        params.half_length * (4.0 / 3.0 - params.masspole * cos_t**2 / total_mass)
    )
    x_acc = temp - polemass_length * theta_acc * cos_t / total_mass
    if lib is np:
        return np.array([x_dot, x_acc, theta_dot, theta_acc], dtype=np.float64)
    return lib.vertcat(x_dot, x_acc, theta_dot, theta_acc)


def rk4_step(state: Any, force: Any, dt: float, params: CartPoleParams = CartPoleParams()) -> Any:
    """One classic Runge-Kutta-4 step of :func:`cartpole_ode` (force held for ``dt`` s)."""
    k1 = cartpole_ode(state, force, params)
    k2 = cartpole_ode(state + dt / 2 * k1, force, params)
    k3 = cartpole_ode(state + dt / 2 * k2, force, params)
    k4 = cartpole_ode(state + dt * k3, force, params)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def band_bounds(
    t: float | np.ndarray, speed: float, amplitude: float, width: float, phase: float
) -> tuple[Any, Any, Any]:
    """``(lower, upper, c_dot)`` of the band at time ``t`` (s); metres and m/s."""
    c = amplitude * np.sin(speed * t + phase)
    c_dot = amplitude * speed * np.cos(speed * t + phase)
    return c - width / 2, c + width / 2, c_dot


def predict_band_centre(c: Any, c_dot: Any, speed: Any, tau: Any) -> Any:
    """Band centre ``tau`` seconds ahead from the current centre ``c`` and rate ``c_dot``.

    Exact for ``c(t) = A sin(speed t + phase)``; numpy or CasADi arguments.
    """
    lib = _lib(speed * tau + c + c_dot)
    return c * lib.cos(speed * tau) + c_dot / speed * lib.sin(speed * tau)


def predict_band_rate(c: Any, c_dot: Any, speed: Any, tau: Any) -> Any:
    """Band centre rate (m/s) ``tau`` seconds ahead (derivative of :func:`predict_band_centre`)."""
    lib = _lib(speed * tau + c + c_dot)
    return -c * speed * lib.sin(speed * tau) + c_dot * lib.cos(speed * tau)


def load_band_configs() -> list[BandConfig]:
    """The configurations stored in ``envs/data/cartpole_band_configs.json``."""
    path = resources.files("tte.envs").joinpath("data", CONFIGS_FILE)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise FileNotFoundError(
            f"{path} is missing; run `make band-configs` (python -m tte.envs.band_configs)"
        ) from err
    configs = [BandConfig(float(c["speed"]), float(c["amplitude"]), float(c["width"])) for c in data["configs"]]
    if not configs:
        raise ValueError(f"{path} holds no band configurations")
    return configs


class ConstrainedCartPoleEnv(gym.Env):
    """CartPole whose cart must stay inside a moving band; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        band_configs: list[BandConfig] | list[dict[str, float]] | None = None,
        max_force: float = MAX_FORCE,
        params: CartPoleParams = CartPoleParams(),
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        if band_configs is None:
            band_configs = load_band_configs()
        self.band_configs = [c if isinstance(c, BandConfig) else BandConfig(**c) for c in band_configs]
        self.max_force = float(max_force)
        self.params = params
        self.dt = DT
        self.theta_limit = THETA_LIMIT

        a_max = max(c.amplitude for c in self.band_configs)
        w_max = max(c.width for c in self.band_configs)
        s_min = min(c.speed for c in self.band_configs)
        s_max = max(c.speed for c in self.band_configs)
        bound_edge = a_max + w_max / 2 + 1e-3
        # x can pass a bound by one step before termination: generous margin.
        big = np.finfo(np.float32).max  # velocities are unbounded (as gymnasium)
        high = np.array(
            [2 * bound_edge + 1.0, big, 2 * self.theta_limit, big, bound_edge, bound_edge,
             a_max * s_max + 1e-3, s_max + 1e-3],
            dtype=np.float32,
        )
        low = -high
        low[7] = max(s_min - 1e-3, 0.0)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._x_view = float(high[0] / 2 + 0.5)  # half the rendered world width, m

        self.state = np.zeros(4)
        self.band = BandConfig(1.0, 0.0, 1.0)
        self.phase = 0.0
        self.t = 0.0

    # -- band --------------------------------------------------------------------------
    def bounds(self, t: float | None = None) -> tuple[float, float, float]:
        """``(lower, upper, c_dot)`` at time ``t`` (default: now)."""
        t = self.t if t is None else t
        b = self.band
        lo, up, c_dot = band_bounds(t, b.speed, b.amplitude, b.width, self.phase)
        return float(lo), float(up), float(c_dot)

    def _obs(self) -> np.ndarray:
        lo, up, c_dot = self.bounds()
        return np.array([*self.state, lo, up, c_dot, self.band.speed], dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        b = self.band
        return {"t": self.t, "band": {"speed": b.speed, "amplitude": b.amplitude,
                                      "width": b.width, "phase": self.phase}}

    # -- gym API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New band and start state.  ``options`` may fix ``speed``, ``amplitude``,
        ``width`` (all three) and/or ``phase`` (rad)."""
        super().reset(seed=seed)
        options = options or {}
        idx = int(self.np_random.integers(len(self.band_configs)))
        band = self.band_configs[idx]
        if {"speed", "amplitude", "width"} <= options.keys():
            band = BandConfig(float(options["speed"]), float(options["amplitude"]), float(options["width"]))
        self.band = band
        self.phase = float(self.np_random.uniform(0.0, 2 * math.pi))
        if "phase" in options:
            self.phase = float(options["phase"])
        self.t = 0.0
        self.state = self.np_random.uniform(-0.05, 0.05, size=4)
        lo, up, _ = self.bounds()
        self.state[0] += (lo + up) / 2
        return self._obs(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        u = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        self.state = rk4_step(self.state, u * self.max_force, self.dt, self.params)
        self.t += self.dt
        lo, up, _ = self.bounds()
        x, theta = self.state[0], self.state[2]
        dropped, outside = abs(theta) > self.theta_limit, bool(x < lo or x > up)
        terminated = bool(dropped or outside)
        info = self._info()
        if terminated:  # why the episode ended (the pole wins if both happen at once)
            info["termination"] = "pole_angle" if dropped else "band"
        return self._obs(), 1.0, terminated, False, info

    # -- rendering (numpy only) --------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """``rgb_array``: ``uint8[400, 600, 3]`` with cart, pole and the band as two red lines."""
        if self.render_mode != "rgb_array":
            return None
        h, w = 400, 600
        img = np.full((h, w, 3), 255, dtype=np.uint8)
        scale = w / (2 * self._x_view)  # px per m

        def px(x_m: float) -> int:
            return int(round(w / 2 + x_m * scale))

        track_y = int(h * 0.7)
        img[track_y : track_y + 2, :] = 0
        lo, up, _ = self.bounds()
        for xb in (lo, up):
            c = px(xb)
            img[40:track_y + 40, max(c - 2, 0) : max(min(c + 2, w), 0)] = (200, 30, 30)
        cart_w, cart_h = 50, 30
        cx = px(float(self.state[0]))
        x0, x1 = max(cx - cart_w // 2, 0), min(cx + cart_w // 2, w)
        if x1 > x0:
            img[track_y - cart_h // 2 : track_y + cart_h // 2, x0:x1] = 0
        pole_len = 2 * self.params.half_length * scale
        theta = float(self.state[2])
        ax, ay = cx, track_y - cart_h // 4
        s = np.linspace(0.0, 1.0, 200)
        xs = (ax + s * pole_len * math.sin(theta)).astype(int)
        ys = (ay - s * pole_len * math.cos(theta)).astype(int)
        for dx in range(-4, 5):
            xx, yy = xs + dx, ys
            ok = (xx >= 0) & (xx < w) & (yy >= 0) & (yy < h)
            img[yy[ok], xx[ok]] = (202, 152, 101)
        yy, xx = np.ogrid[:h, :w]
        img[(yy - ay) ** 2 + (xx - ax) ** 2 <= 25] = (129, 132, 203)
        return img
