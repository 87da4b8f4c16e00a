"""Wheel and body physics of the differential-drive robot.

Model, per wheel (rim speed v [m/s], set-point u [m/s] clamped to ±wheel_speed_max):

    first-order response    Δv = (u - v)(1 - exp(-h / τ))         over one substep h [s]
    acceleration limit      |Δv| <= wheel_accel_max · h
    torque limit            |(m/2)(Δv/h) + c·v| <= wheel_torque_max / wheel_radius
                            (each wheel carries half the mass m; c is the linear damping)
    disturbance             v += d(t) · h, d an Ornstein-Uhlenbeck acceleration [m/s^2]
                            (std disturbance_std, correlation time disturbance_correlation_time):
                            the paper's random, time-varying external interference
    holding                 a wheel commanded to 0 whose response (before the disturbance) is
                            slower than holding_speed stops: static friction holds a standing
                            wheel against the disturbance, whatever the substep h

The ground moves with v_ground = v (1 - s), s an optional OU slip ratio per wheel (std slip_std);
the encoders see the rim speed v, plus optional white noise (encoder_noise_std) when read.
The body twist comes from the ground speeds (v = (v_R + v_L)/2, ω = (v_R - v_L)/track) averaged
over the substep, integrated with the exact arc (robotd.planning.kinematics.integrate_arc).
All randomness comes from the generator handed in, so a seed reproduces a run exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from robotd.planning.kinematics import integrate_arc, wheels_to_twist
from robotd.planning.params import RobotParams

FloatArray = NDArray[np.float64]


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
    [left, right] [m/s]. wheel_angles: (2,) cumulative rim angle [rad] (what an encoder counts).
    """

    def __init__(
        self,
        pose: FloatArray,
        robot: RobotParams,
        params: PhysicsParams,
        rng: np.random.Generator,
    ) -> None:
        self.pose = np.asarray(pose, dtype=float).copy()
        self.robot = robot
        self.params = params
        # independent streams, so enabling slip does not change the disturbance sequence
        self._disturbance_rng, self._slip_rng = rng.spawn(2)
        self.wheel_speeds = np.zeros(2)
        self.wheel_angles = np.zeros(2)
        self.disturbance = np.zeros(2)
        self.slip = np.zeros(2)
        self.distance_travelled = 0.0

    def wheel_increment(self, setpoints: FloatArray, h: float) -> FloatArray:
        """Change of rim speed (2,) [m/s] over h [s] toward setpoints, before the disturbance."""
        p = self.params
        u = np.clip(setpoints, -p.wheel_speed_max, p.wheel_speed_max)
        dv = (u - self.wheel_speeds) * (1.0 - math.exp(-h / p.wheel_time_constant))
        dv = np.clip(dv, -p.wheel_accel_max * h, p.wheel_accel_max * h)
        force_max = p.wheel_torque_max / self.robot.wheel_radius
        half_mass = 0.5 * p.mass
        resist = p.damping * self.wheel_speeds
        lo = (-force_max - resist) / half_mass * h
        hi = (force_max - resist) / half_mass * h
        return np.clip(dv, lo, hi)

    def substep(self, setpoints: FloatArray, h: float) -> None:
        """Advance wheels and pose by one substep h [s] with the given rim set-points (2,) [m/s]."""
        p = self.params
        before = self.wheel_speeds.copy()
        self.disturbance = _ou_step(
            self.disturbance, p.disturbance_std, p.disturbance_correlation_time, h, self._disturbance_rng
        )
        driven = before + self.wheel_increment(setpoints, h)
        after = driven + self.disturbance * h
        hold = (np.abs(setpoints) < 1e-9) & (np.abs(driven) < p.holding_speed)
        after[hold] = 0.0
        self.wheel_speeds = after
        self.wheel_angles = self.wheel_angles + 0.5 * (before + after) * h / self.robot.wheel_radius
        self.slip = np.clip(_ou_step(self.slip, p.slip_std, p.slip_correlation_time, h, self._slip_rng), -0.5, 0.5)
        ground = 0.5 * (before + after) * (1.0 - self.slip)
        v, omega = wheels_to_twist(ground, self.robot.half_track)
        self.pose = integrate_arc(self.pose, float(v), float(omega), h)
        self.distance_travelled += abs(float(v)) * h

    def encoder_speeds(self, rng: np.random.Generator) -> FloatArray:
        """Rim speeds (2,) [m/s] as the encoders report them (with the configured noise)."""
        noise = self.params.encoder_noise_std
        if noise == 0.0:
            return self.wheel_speeds.copy()
        return self.wheel_speeds + noise * rng.standard_normal(2)
