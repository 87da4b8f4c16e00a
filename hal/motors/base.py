"""The wheel-motor interface, its lifecycle, read-only state, errors and the backend registry.

Lifecycle in the manner of ros2_control's hardware interface::

    unconfigured --configure()--> inactive --activate()--> active
          ^                       |  ^  <--deactivate()--  |  |
          |                       |  +--clear_and_activate-+  | estop(): active -> inactive
          +------ shutdown() from any state -> finalized -----+

inactive = communicating, reading state, no motion; active = axes armed, commands accepted.
The base class enforces the transitions and validates commands; a backend implements the
private hooks (`_configure`, `_activate`, ...), as python-can's BusABC does for its interfaces.
Backends are found by name in `BACKENDS` (module:class, imported lazily).
"""

from __future__ import annotations

import abc
import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Final, Literal

from hal.component import Component, Lifecycle, LifecycleError
from hal.health import Health

from .config import MotorsConfig

Wheel = Literal["left", "right"]
WHEELS: Final[tuple[Wheel, Wheel]] = ("left", "right")


class MotorError(Exception):
    """Base of every motor driver error."""


class BackendNotFoundError(MotorError):
    """The configured backend name is not registered, or its module or class cannot be loaded."""


class MotorBusError(MotorError):
    """The bus could not be opened, or a frame could not be sent."""


class MotorTimeoutError(MotorError):
    """A device did not answer in time (no heartbeat, state not confirmed)."""


class MotorStateError(MotorError, LifecycleError):
    """The call is not allowed in the driver's current lifecycle state."""


@dataclass(frozen=True, slots=True)
class WheelState:
    """Read-only snapshot of one wheel.

    position: wheel angle [rad], cumulative, positive rolling forward; velocity: rim speed [m/s],
    positive forward (REP-103 x). None until the first encoder estimate. Ages in seconds (inf
    if never heard). position_epoch counts the times the node fell silent on the bus for longer
    than the heartbeat timeout and spoke again: it may have restarted, so positions of different
    epochs are not comparable (odometry re-baselines).
    """

    node_id: int
    position: float | None
    velocity: float | None
    axis_state: str
    axis_state_code: int | None
    axis_error: int
    axis_errors: tuple[str, ...]
    heartbeat_age: float
    encoder_age: float
    bus_voltage: float | None = None
    bus_current: float | None = None
    position_epoch: int = 0


@dataclass(frozen=True, slots=True)
class MotorsState:
    """Snapshot of the motor pair: lifecycle, both wheels, the last command [rim m/s], health."""

    lifecycle: Lifecycle
    left: WheelState
    right: WheelState
    command: tuple[float, float]
    health: dict[str, Any] = field(default_factory=dict)

    def wheel(self, name: Wheel) -> WheelState:
        return self.left if name == "left" else self.right


class MotorDriver(Component, abc.ABC):
    """Two wheel motors behind one interface. Public methods enforce the lifecycle; backends
    implement the hooks. Coroutines run on the asyncio loop that owns the driver.

    The HAL component contract (hal.component): configure / activate / deactivate / cleanup /
    shutdown, `state()` (a `MotorsState` with health), `async with`, a ResourceWarning when a
    configured driver is garbage-collected without shutdown(). `cleanup()` closes the bus and
    leaves the driver unconfigured, so that `configure()` can follow on the same object.
    """

    component_name = "motors"

    def __init__(self, config: MotorsConfig) -> None:
        self.config = config
        self.health = Health(name="motors", stale_after=config.encoder_staleness)
        self._lifecycle: Lifecycle = Lifecycle.UNCONFIGURED
        self._command: tuple[float, float] = (0.0, 0.0)

    @property
    def lifecycle(self) -> Lifecycle:
        return self._lifecycle

    def _require(self, *allowed: Lifecycle | str, action: str) -> None:
        if self._lifecycle not in allowed:
            names = " or ".join(str(a) for a in allowed)
            raise MotorStateError(f"{action} needs lifecycle {names}, driver is {self._lifecycle}")

    async def configure(self) -> None:
        """Open the bus, see both devices, set control mode and limits: communicating, no motion.

        On failure the bus is closed again and the driver stays unconfigured (retry is allowed).
        """
        self._require("unconfigured", action="configure()")
        await self._configure()
        self._lifecycle = Lifecycle.INACTIVE

    async def activate(self) -> None:
        """Clear errors and arm both axes (closed-loop control), confirmed by the devices."""
        self._require("inactive", action="activate()")
        await self._arm()
        self._command = (0.0, 0.0)
        self._lifecycle = Lifecycle.ACTIVE

    async def clear_and_activate(self) -> None:
        """The explicit re-arm after a watchdog expiry, an e-stop or a motor error: clear errors,
        closed-loop control, confirmed. Allowed while inactive and while active (axes disarmed
        by the device)."""
        self._require("inactive", "active", action="clear_and_activate()")
        self._lifecycle = Lifecycle.INACTIVE
        await self._arm()
        self._command = (0.0, 0.0)
        self._lifecycle = Lifecycle.ACTIVE

    def command(self, left: float, right: float) -> None:
        """Wheel rim speeds [m/s], positive forward. Non-finite input commands zero on both wheels
        (counted "bad_command"); magnitudes above velocity_limit are clamped ("command_clamped")."""
        self._require("active", action="command()")
        if not (math.isfinite(left) and math.isfinite(right)):
            self.health.count("bad_command")
            left = right = 0.0
        limit = self.config.velocity_limit
        clamped = (min(max(left, -limit), limit), min(max(right, -limit), limit))
        if clamped != (left, right):
            self.health.count("command_clamped")
        self._command = clamped
        self._send_velocity(*clamped)

    async def deactivate(self) -> None:
        """Zero velocity, axes to IDLE, confirmed. The driver is inactive afterwards even if the
        confirmation times out (MotorTimeoutError)."""
        self._require("active", action="deactivate()")
        self._lifecycle = Lifecycle.INACTIVE
        self._command = (0.0, 0.0)
        await self._disarm()

    def estop(self) -> None:
        """Send an emergency stop to both axes (they disarm with ESTOP_REQUESTED). Synchronous,
        allowed whenever the bus is open; an active driver becomes inactive."""
        self._require("inactive", "active", action="estop()")
        if self._lifecycle == "active":
            self._lifecycle = Lifecycle.INACTIVE
        self._command = (0.0, 0.0)
        self._send_estop()

    async def cleanup(self) -> None:
        """Inactive -> unconfigured: stop reading and close what the driver opened; configure()
        may follow on the same driver (a re-configure in place)."""
        self._require("inactive", action="cleanup()")
        await self._shutdown(was_active=False)
        self._lifecycle = Lifecycle.UNCONFIGURED

    async def shutdown(self) -> None:
        """Idempotent: disarm if active (best effort), stop reading, close what the driver opened."""
        if self._lifecycle == "finalized":
            return
        was = self._lifecycle
        self._lifecycle = Lifecycle.FINALIZED
        await self._shutdown(was_active=was == "active")

    @abc.abstractmethod
    def state(self) -> MotorsState:
        """Read-only snapshot of both wheels and the driver's health."""

    @abc.abstractmethod
    async def _configure(self) -> None: ...

    @abc.abstractmethod
    async def _arm(self) -> None: ...

    @abc.abstractmethod
    async def _disarm(self) -> None: ...

    @abc.abstractmethod
    def _send_velocity(self, left: float, right: float) -> None: ...

    @abc.abstractmethod
    def _send_estop(self) -> None: ...

    @abc.abstractmethod
    async def _shutdown(self, was_active: bool) -> None: ...


# --- backend registry -------------------------------------------------------------------------

BACKENDS: Final[dict[str, tuple[str, str]]] = {
    "odrive_can": ("hal.motors.odrive_can", "OdriveCanMotors"),
}


def load_backend(name: str) -> type[MotorDriver]:
    """The driver class registered as `name`, imported on first use."""
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError:
        raise BackendNotFoundError(
            f"unknown motors backend {name!r}; available: {', '.join(sorted(BACKENDS))}"
        ) from None
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BackendNotFoundError(f"motors backend {name!r}: cannot import {module_name}: {exc}") from exc
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, MotorDriver)):
        raise BackendNotFoundError(f"motors backend {name!r}: {module_name}.{class_name} is not a MotorDriver")
    return cls


def create_motor_driver(
    config: MotorsConfig, *, backend: type[MotorDriver] | str | None = None, **backend_options: Any
) -> MotorDriver:
    """Build the configured driver. `backend` overrides config.backend (a name or a class, for
    tests); `backend_options` go to the backend's constructor (e.g. ``bus=`` for OdriveCanMotors)."""
    cls = backend if isinstance(backend, type) else load_backend(backend or config.backend)
    return cls(config, **backend_options)
