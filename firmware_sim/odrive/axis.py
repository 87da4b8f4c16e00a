"""One simulated ODrive axis: state machine, velocity controller input stage, watchdog. No I/O.

Behaviour modelled on firmware 0.5.x as far as robotd uses it:

- states IDLE and CLOSED_LOOP_CONTROL; other requested states are counted and ignored; a request
  for closed loop while an axis error is set is refused (the axis stays IDLE, errors unchanged);
- velocity control only: in any other control mode the velocity target is 0 (the axis holds);
- input modes PASSTHROUGH (setpoint = input) and VEL_RAMP (setpoint moves towards the input at
  vel_ramp_rate); other input modes behave as PASSTHROUGH and are counted;
- the setpoint is clamped to +-vel_limit;
- watchdog: every frame to the node feeds it (the twin calls `feed_watchdog`); while armed, no
  feed for longer than watchdog_timeout sets the watchdog error bit and disarms to IDLE;
- Estop sets ESTOP_REQUESTED and disarms; Clear_Errors clears every error bit (not the state);
- disarming zeroes the input and the setpoint, so re-arming starts from standstill.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from hal.motors.odrive_protocol import (
    AxisError,
    AxisState,
    BusVoltageCurrent,
    ClearErrors,
    Cmd,
    ControlMode,
    EncoderEstimates,
    Estop,
    GetRequest,
    Heartbeat,
    InputMode,
    Message,
    SetAxisState,
    SetControllerMode,
    SetInputVel,
    SetLimits,
)


@dataclass(frozen=True)
class AxisSettings:
    """Fixed parameters of a simulated axis (motor units: turns, turns/s, turns/s^2)."""

    watchdog_timeout: float = 0.5
    watchdog_error_bit: int = int(AxisError.WATCHDOG_TIMER_EXPIRED)
    vel_limit: float = 2.0
    current_limit: float = 10.0
    vel_ramp_rate: float = 1.0
    control_mode: int = int(ControlMode.POSITION_CONTROL)
    input_mode: int = int(InputMode.PASSTHROUGH)
    bus_voltage: float = 24.0


class OdriveAxis:
    """State of one axis. `handle` applies a host message and returns the answers to send;
    `update` advances the controller by dt and returns the velocity setpoint [turns/s]."""

    def __init__(self, node_id: int, settings: AxisSettings) -> None:
        self.node_id = node_id
        self.settings = settings
        self.state = AxisState.IDLE
        self.axis_error = 0
        self.motor_flags = 0
        self.control_mode = settings.control_mode
        self.input_mode = settings.input_mode
        self.vel_limit = settings.vel_limit
        self.current_limit = settings.current_limit
        self.input_vel = 0.0
        self.torque_ff = 0.0
        self.vel_setpoint = 0.0
        self.last_feed = 0.0
        self.counters: Counter[str] = Counter()

    @property
    def armed(self) -> bool:
        return self.state == AxisState.CLOSED_LOOP_CONTROL

    def feed_watchdog(self, now: float) -> None:
        self.last_feed = now

    def disarm(self) -> None:
        self.state = AxisState.IDLE
        self.input_vel = 0.0
        self.vel_setpoint = 0.0

    def raise_error(self, bits: int, motor_flag: bool = False) -> None:
        """Set axis error bits and disarm (a motor error sets the heartbeat's motor flag too)."""
        self.axis_error |= bits
        if motor_flag:
            self.motor_flags = 1
        self.disarm()

    def handle(self, message: Message, now: float, position: float, velocity: float) -> list[Message]:
        """Apply a host message; position [turns] and velocity [turns/s] answer requests."""
        match message:
            case Estop():
                self.raise_error(int(AxisError.ESTOP_REQUESTED))
            case SetAxisState(requested_state=requested):
                self._request_state(requested, now)
            case SetControllerMode(control_mode=control, input_mode=inp):
                self.control_mode = control
                self.input_mode = inp
                if control != ControlMode.VELOCITY_CONTROL:
                    self.counters["unsupported_control_mode"] += 1
                if inp not in (InputMode.PASSTHROUGH, InputMode.VEL_RAMP):
                    self.counters["unsupported_input_mode"] += 1
            case SetInputVel(velocity=vel, torque_ff=torque):
                self.input_vel = vel
                self.torque_ff = torque
            case SetLimits(velocity_limit=vel_limit, current_limit=current_limit):
                if vel_limit < 0.0 or current_limit < 0.0:
                    self.counters["bad_limits"] += 1
                else:
                    self.vel_limit = vel_limit
                    self.current_limit = current_limit
            case ClearErrors():
                self.axis_error = 0
                self.motor_flags = 0
            case GetRequest(cmd=Cmd.GET_ENCODER_ESTIMATES):
                return [EncoderEstimates(position, velocity)]
            case GetRequest(cmd=Cmd.GET_BUS_VOLTAGE_CURRENT):
                return [BusVoltageCurrent(self.settings.bus_voltage, self.bus_current(velocity))]
            case _:
                self.counters["unhandled_message"] += 1
        return []

    def _request_state(self, requested: int, now: float) -> None:
        if requested == AxisState.IDLE:
            self.disarm()
        elif requested == AxisState.CLOSED_LOOP_CONTROL:
            if self.axis_error:
                self.counters["arm_refused"] += 1
                return
            if not self.armed:
                self.vel_setpoint = 0.0
                self.feed_watchdog(now)
            self.state = AxisState.CLOSED_LOOP_CONTROL
        else:
            self.counters["unsupported_state_request"] += 1

    def update(self, dt: float, now: float) -> float:
        """Run the watchdog and the input stage for dt seconds; the velocity setpoint [turns/s]."""
        timeout = self.settings.watchdog_timeout
        if self.armed and timeout > 0.0 and now - self.last_feed > timeout:
            self.counters["watchdog_expired"] += 1
            self.raise_error(self.settings.watchdog_error_bit)
        if not self.armed:
            self.vel_setpoint = 0.0
            return 0.0
        target = self.input_vel if self.control_mode == ControlMode.VELOCITY_CONTROL else 0.0
        target = min(max(target, -self.vel_limit), self.vel_limit)
        if self.input_mode == InputMode.VEL_RAMP:
            step = self.settings.vel_ramp_rate * dt
            self.vel_setpoint += min(max(target - self.vel_setpoint, -step), step)
        else:
            self.vel_setpoint = target
        return self.vel_setpoint

    def heartbeat(self) -> Heartbeat:
        return Heartbeat(self.axis_error, int(self.state), self.motor_flags, 0, 0)

    def bus_current(self, velocity: float) -> float:
        """A plausible DC bus current [A]: a small idle draw, more when armed and moving (not physics)."""
        return 0.05 + (0.3 + 0.1 * abs(velocity) if self.armed else 0.0)
