"""Wheel and body physics of the differential-drive robot: the twin's own model and integrator.

State (world frame, REP-103): pose x, y [m], yaw [rad]; rim speeds v = [v_L, v_R] [m/s]; wheel
angles [rad]; path length [m]. Over one substep h [s] the inputs are held: the set-points u
(clamped to ±wheel_speed_max), a random acceleration d and a slip ratio s per wheel. The state
follows the ODE

    drive          a = clip((u - v) / τ, ±wheel_accel_max)         (the motor's velocity loop)
    torque limit   a clipped to [(-F - c v - f(v)) / (m/2), (F - c v - f(v)) / (m/2)]
                   F = wheel_torque_max / wheel_radius, c the viscous damping, f(v) the rolling
                   friction rolling_friction · tanh(v / 0.01 m/s); each wheel carries half the mass
    wheels         dv/dt = a + d,   d(angle)/dt = v / wheel_radius
    ground         g = v (1 - s)  (slip: the ground moves slower than the rim)
    body           dx/dt = V cos yaw, dy/dt = V sin yaw, dyaw/dt = Ω,
                   V = (g_R + g_L) / 2, Ω = (g_R - g_L) / track_width

integrated with the classical fourth-order Runge-Kutta method (a substep is split into RK4 steps
no longer than τ/2, inside RK4's stability region even for a stiff, fast wheel). d is an Ornstein-Uhlenbeck
acceleration (std disturbance_std, correlation time disturbance_correlation_time: the paper's
random, time-varying external interference), s an optional OU slip ratio (std slip_std); both are
advanced exactly between substeps. Holding: a wheel commanded to 0 whose speed at the end of the
substep (without the disturbance) would be below holding_speed is held still for the whole
substep (speed 0, no disturbance), as static friction holds a standing wheel. The
encoders see the rim speed v, plus optional white noise (encoder_noise_std) when read. All
randomness comes from the generator handed in, so a seed reproduces a run exactly.

This is the twin's own code: it shares nothing with robotd's planning kinematics, so a model error
there shows in the benchmarks. The robot's numbers come from `firmware_sim.truth.RobotTruth`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from firmware_sim.truth import RobotTruth

FloatArray = NDArray[np.float64]

_FRICTION_SPEED = 0.01  # [m/s] rolling friction reaches 76 % of its value at this rim speed (tanh)
_STIFF_STEP = 0.5  # RK4 steps no longer than this many wheel time constants
_MAX_RK4_STEPS = 1000  # per substep

# state vector layout
_X, _Y, _YAW, _VL, _VR, _AL, _AR, _S = range(8)


class PhysicsParams(BaseModel):
    """Parameters of the simulated drive; every value SI. A scenario's [physics] table overrides them."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    substep: float = Field(0.01, gt=0, le=0.05, description="integration step [s] (finer than the 0.1 s control)")
    wheel_time_constant: float = Field(0.08, gt=0, description="first-order wheel-speed time constant τ [s]")
    wheel_accel_max: float = Field(2.0, gt=0, description="drive's rim acceleration limit [m/s^2]")
    wheel_torque_max: float = Field(1.0, gt=0, description="motor torque limit per wheel [N m]")
    wheel_speed_max: float = Field(0.6, gt=0, description="motor's top rim speed [m/s]; set-points are clamped")
    mass: float = Field(2.5, gt=0, description="robot mass [kg] (table 1)")
    damping: float = Field(0.02, ge=0, description="linear damping per wheel [N s/m] (table 1)")
    rolling_friction: float = Field(0.05, ge=0, description="rolling (Coulomb) friction force per wheel [N]")
    disturbance_std: float = Field(0.3, ge=0, description="std of the random wheel acceleration [m/s^2]")
    disturbance_correlation_time: float = Field(0.5, gt=0, description="correlation time of the disturbance [s]")
    holding_speed: float = Field(0.01, ge=0, description="a wheel commanded to 0 below this rim speed stops [m/s]")
    slip_std: float = Field(0.0, ge=0, le=0.5, description="std of the wheel slip ratio (0 = no slip)")
    slip_correlation_time: float = Field(1.0, gt=0, description="correlation time of the slip ratio [s]")
    encoder_noise_std: float = Field(0.0, ge=0, description="white noise on the encoder speed reading [m/s]")


def _ou_step(x: FloatArray, std: float, tau: float, h: float, rng: np.random.Generator) -> FloatArray:
    """Exact Ornstein-Uhlenbeck update over h [s] with stationary std and correlation time tau."""
    if std == 0.0:
        return np.zeros_like(x)
    phi = math.exp(-h / tau)
    return phi * x + std * math.sqrt(1.0 - phi * phi) * rng.standard_normal(x.shape)


class DriveState:
    """State and integration of the two driven wheels and the body pose.

    pose: (3,) x, y [m], yaw [rad] in the world frame. wheel_speeds: (2,) realised rim speeds
    [left, right] [m/s]. wheel_angles: (2,) cumulative wheel angle [rad] (what an encoder counts).
    """

    def __init__(
        self,
        pose: FloatArray,
        robot: RobotTruth,
        params: PhysicsParams,
        rng: np.random.Generator,
    ) -> None:
        self.robot = robot
        self.params = params
        # independent streams, so enabling slip does not change the disturbance sequence
        self._disturbance_rng, self._slip_rng = rng.spawn(2)
        self._state = np.zeros(8)
        self._state[:3] = np.asarray(pose, dtype=float)[:3]
        self.disturbance = np.zeros(2)
        self.slip = np.zeros(2)

    # ------------------------------------------------------------------ views of the state
    @property
    def pose(self) -> FloatArray:
        return self._state[_X : _YAW + 1].copy()

    @property
    def wheel_speeds(self) -> FloatArray:
        return self._state[_VL : _VR + 1].copy()

    @property
    def wheel_angles(self) -> FloatArray:
        return self._state[_AL : _AR + 1].copy()

    @property
    def distance_travelled(self) -> float:
        return float(self._state[_S])

    # ------------------------------------------------------------------ dynamics
    def _drive_acceleration(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """(2,) rim acceleration [m/s^2] the motors produce at rim speed v toward set-points u."""
        p = self.params
        a = np.clip((u - v) / p.wheel_time_constant, -p.wheel_accel_max, p.wheel_accel_max)
        force_max = p.wheel_torque_max / self.robot.wheel_radius
        resist = p.damping * v + p.rolling_friction * np.tanh(v / _FRICTION_SPEED)
        half_mass = 0.5 * p.mass
        return np.clip(a, (-force_max - resist) / half_mass, (force_max - resist) / half_mass)

    def _derivative(self, y: FloatArray, u: FloatArray, d: FloatArray, slip: FloatArray,
                    held: NDArray[np.bool_]) -> FloatArray:
        v = np.where(held, 0.0, y[_VL : _VR + 1])
        ground = v * (1.0 - slip)
        speed = 0.5 * (ground[0] + ground[1])
        yaw_rate = (ground[1] - ground[0]) / self.robot.track_width
        out = np.empty(8)
        out[_X] = speed * math.cos(y[_YAW])
        out[_Y] = speed * math.sin(y[_YAW])
        out[_YAW] = yaw_rate
        out[_VL : _VR + 1] = np.where(held, 0.0, self._drive_acceleration(u, v) + d)
        out[_AL : _AR + 1] = v / self.robot.wheel_radius
        out[_S] = abs(speed)
        return out

    def _rk4(self, y: FloatArray, u: FloatArray, d: FloatArray, slip: FloatArray, h: float,
             held: NDArray[np.bool_]) -> FloatArray:
        k1 = self._derivative(y, u, d, slip, held)
        k2 = self._derivative(y + 0.5 * h * k1, u, d, slip, held)
        k3 = self._derivative(y + 0.5 * h * k2, u, d, slip, held)
        k4 = self._derivative(y + h * k3, u, d, slip, held)
        return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _steps(self, h: float) -> int:
        return min(_MAX_RK4_STEPS, max(1, math.ceil(h / (_STIFF_STEP * self.params.wheel_time_constant) - 1e-9)))

    def _motor_only(self, u: FloatArray, h: float) -> FloatArray:
        """(2,) rim speeds after h [s] under the motors alone (no disturbance), RK4."""
        n = self._steps(h)
        dt = h / n
        v = self._state[_VL : _VR + 1].copy()
        for _ in range(n):
            k1 = self._drive_acceleration(u, v)
            k2 = self._drive_acceleration(u, v + 0.5 * dt * k1)
            k3 = self._drive_acceleration(u, v + 0.5 * dt * k2)
            k4 = self._drive_acceleration(u, v + dt * k3)
            v = v + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return v

    def _integrate(self, u: FloatArray, h: float, held: NDArray[np.bool_]) -> FloatArray:
        n = self._steps(h)
        y = self._state.copy()
        y[_VL : _VR + 1][held] = 0.0
        for _ in range(n):
            y = self._rk4(y, u, self.disturbance, self.slip, h / n, held)
        return y

    def substep(self, setpoints: FloatArray, h: float) -> None:
        """Advance wheels and pose by one substep h [s] with the given rim set-points (2,) [m/s]."""
        p = self.params
        u = np.clip(np.asarray(setpoints, dtype=float), -p.wheel_speed_max, p.wheel_speed_max)
        self.disturbance = _ou_step(
            self.disturbance, p.disturbance_std, p.disturbance_correlation_time, h, self._disturbance_rng
        )
        self.slip = np.clip(_ou_step(self.slip, p.slip_std, p.slip_correlation_time, h, self._slip_rng), -0.5, 0.5)
        hold = np.abs(u) < 1e-9
        if hold.any():
            hold &= np.abs(self._motor_only(u, h)) < p.holding_speed
        self._state = self._integrate(u, h, hold)

    def encoder_speeds(self, rng: np.random.Generator) -> FloatArray:
        """Rim speeds (2,) [m/s] as the encoders report them (with the configured noise)."""
        noise = self.params.encoder_noise_std
        if noise == 0.0:
            return self.wheel_speeds
        return self.wheel_speeds + noise * rng.standard_normal(2)
