"""robotctl: talk to a running robotd over zenoh, or plot a recorded run.

Exit status: 0 done (command accepted), 1 command rejected by the robot, 2 bad usage or
unreadable file, 3 no answer (no daemon, nobody listening, timeout, or access denied).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from robotd import __version__
from robotd.service.messages import COMMANDS, valid_robot_id
from robotd.service.zenoh_config import DEFAULT_LISTEN, ZenohConfigError, client_config, read_password

EXIT_OK, EXIT_REJECTED, EXIT_USAGE, EXIT_NO_ANSWER = 0, 1, 2, 3


class _Failure(Exception):
    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


# --------------------------------------------------------------------------- formatting
def _num(value: Any, fmt: str = ".2f", unit: str = "") -> str:
    if value is None:
        return "-"
    return f"{value:{fmt}}{unit}"


def format_state(state: dict[str, Any], now_ns: int | None = None) -> list[str]:
    """Lines describing a state message."""
    p, v = state["pose"], state["velocity"]
    age = ""
    if now_ns is not None:
        age = f"  ({max(0.0, (now_ns - state['stamp_ns']) / 1e9):.1f} s ago)"
    lines = [
        f"{state['robot_id']}: {state['mode']}{' - ' + state['reason'] if state.get('reason') else ''}{age}",
        f"  pose  x {p['x']:.2f} m  y {p['y']:.2f} m  yaw {math.degrees(p['yaw']):.1f} deg ({state['frame']})",
        f"  speed v {v['v']:.2f} m/s  omega {v['omega']:.2f} rad/s"
        f"  wheels L {state['wheel_speeds']['left']:.2f} R {state['wheel_speeds']['right']:.2f} m/s",
    ]
    goal = state.get("goal")
    if goal is None:
        lines.append("  goal  none")
    else:
        yaw = "" if goal.get("yaw") is None else f" yaw {math.degrees(goal['yaw']):.1f} deg"
        lines.append(
            f"  goal  ({goal['x']:.2f}, {goal['y']:.2f}){yaw} +-{goal['tolerance']:.2f} m,"
            f" {_num(state.get('distance_to_goal'), '.2f', ' m')} away"
        )
    lines.append(f"  step  {state['step_ms']:.1f} ms  cycle {state['cycle']}")
    return lines


def format_health(health: dict[str, Any]) -> list[str]:
    """Lines describing a health message."""
    loop = health["loop"]
    lines = [
        f"health: {health['overall']}  loop {loop['cycles']} cycles, {loop['overruns']} overruns,"
        f" last {loop['last_cycle_ms']:.1f} ms, max {loop['max_cycle_ms']:.1f} ms"
    ]
    width = max((len(c["name"]) for c in health["components"]), default=0)
    for c in health["components"]:
        counters = " ".join(f"{k}={v}" for k, v in sorted(c["counters"].items()))
        fault = f"  fault: {c['fault']}" if c.get("fault") else ""
        lines.append(f"  {c['name']:<{width}}  {c['state']:<5}  age {_num(c.get('age_s'), '.2f', ' s')}  {counters}{fault}")
    return lines


# --------------------------------------------------------------------------- zenoh
def _password(args: argparse.Namespace) -> str | None:
    if args.password_file is not None:
        try:
            return read_password(args.password_file)
        except ZenohConfigError as exc:
            raise _Failure(EXIT_USAGE, str(exc).replace("zenoh.auth.password_file", "--password-file")) from exc
    if args.password is not None:
        return args.password
    return os.environ.get("ROBOTCTL_PASSWORD") if args.user is not None else None


def _open(args: argparse.Namespace) -> Any:
    from robotd.service.zenoh_link import ZenohLinkError, open_client

    password = _password(args)
    if args.user is None and password is not None:
        raise _Failure(EXIT_USAGE, "a password needs --user")
    if args.user is not None and password is None:
        raise _Failure(EXIT_USAGE, f"--user {args.user} needs --password, --password-file or $ROBOTCTL_PASSWORD")
    try:
        conf = client_config(args.connect, args.user, password)
    except (ZenohConfigError, ValueError) as exc:
        raise _Failure(EXIT_USAGE, str(exc)) from exc
    try:
        return open_client(conf, args.connect)
    except ZenohLinkError as exc:
        raise _Failure(EXIT_NO_ANSWER, str(exc)) from exc


def _with_session(args: argparse.Namespace, body: Callable[[Any], int]) -> int:
    session = _open(args)
    try:
        return body(session)
    finally:
        session.close()


def cmd_status(args: argparse.Namespace, out: TextIO) -> int:
    from robotd.service.zenoh_link import fetch_latest

    def body(session: Any) -> int:
        state = fetch_latest(session, args.robot_id, "state", timeout=args.timeout)
        if state is None:
            raise _Failure(
                EXIT_NO_ANSWER,
                f"no state from robot/{args.robot_id} within {args.timeout:g} s"
                f" via {', '.join(args.connect)}: is robotd running with that robot id?",
            )
        health = fetch_latest(session, args.robot_id, "health", timeout=args.timeout)
        lines = format_state(state, time.time_ns())
        lines += format_health(health) if health is not None else ["health: no message yet"]
        print("\n".join(lines), file=out)
        return EXIT_OK

    return _with_session(args, body)


#: counter names that mean something went wrong (robotctl watch shows only these, and only when > 0)
ABNORMAL = ("error", "fail", "lost", "drop", "bad", "overrun", "miss", "skip", "timeout", "invalid", "reject",
            "stale", "garbage", "non_finite", "nonfinite", "jump", "fault", "estop", "withheld", "no_pose",
            "implausible", "stuck", "frozen", "clamped")
WATCH_WIDTH = 80
_RED, _YELLOW, _BOLD, _RESET = "\x1b[31;1m", "\x1b[33m", "\x1b[1m", "\x1b[0m"
_BAD_MODES = {"estop": _RED, "fault": _RED, "braking": _YELLOW, "unreachable": _YELLOW, "stopped": _YELLOW}
_BAD_STATES = {"fault": _RED, "down": _RED, "stale": _YELLOW}


def abnormal_counters(counters: dict[str, int]) -> dict[str, int]:
    """The counters whose name says trouble and whose value is not 0."""
    return {k: v for k, v in sorted(counters.items()) if v and any(word in k for word in ABNORMAL)}


def _fit(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "~"


def format_watch(
    state: dict[str, Any] | None,
    health: dict[str, Any] | None,
    ultrasonic: dict[str, Any] | None,
    events: Sequence[dict[str, Any]],
    now_ns: int,
    *,
    stale_after: float = 1.0,
    color: bool = False,
    width: int = WATCH_WIDTH,
) -> list[str]:
    """The compact watch screen: every line at most ``width`` columns (colour codes not counted)."""
    lines: list[tuple[str, str]] = []  # (text, colour)

    def add(text: str, colour: str = "") -> None:
        lines.append((_fit(text, width), colour))

    if state is None:
        add("waiting for state ...")
    else:
        p, v = state["pose"], state["velocity"]
        age = max(0.0, (now_ns - state["stamp_ns"]) / 1e9)
        stale = age > stale_after
        reason = f" - {state['reason']}" if state.get("reason") else ""
        add(f"{state['robot_id']}  {state['mode'].upper()}  {age:.1f} s ago{'  STALE' if stale else ''}{reason}",
            _RED if stale else _BAD_MODES.get(state["mode"], _BOLD))
        add(f"pose  x {p['x']:7.2f}  y {p['y']:7.2f} m  yaw {math.degrees(p['yaw']):6.1f} deg"
            f"   v {v['v']:5.2f} m/s  w {v['omega']:5.2f} rad/s")
        goal = state.get("goal")
        if goal is None:
            add("goal  none")
        else:
            add(f"goal  ({goal['x']:.2f}, {goal['y']:.2f}) +-{goal['tolerance']:.2f} m,"
                f" {_num(state.get('distance_to_goal'), '.2f', ' m')} away   step {state['step_ms']:.1f} ms")
    if ultrasonic is not None:
        parts = []
        worst = ""
        for r in ultrasonic["readings"]:
            value = "  -- " if r.get("range_m") is None else f"{r['range_m']:5.2f}"
            flag = "" if r["state"] == "ok" else f"({r['state']})"
            worst = _BAD_STATES.get(r["state"], "") or worst
            parts.append(f"{r['name']} {value}{flag}")
        add("range " + "  ".join(parts) + " m", worst)
    if health is None:
        add("health: no message yet")
    else:
        loop = health["loop"]
        add(f"health {health['overall']}  loop {loop['cycles']} cycles, {loop['overruns']} overruns,"
            f" last {loop['last_cycle_ms']:.1f} ms", _BAD_STATES.get(health["overall"], ""))
        for c in health["components"]:
            bad = abnormal_counters(c["counters"])
            if c["state"] == "ok" and not bad and not c.get("fault"):
                continue
            counters = " ".join(f"{k}={v}" for k, v in bad.items())
            fault = f" {c['fault']}" if c.get("fault") else ""
            add(f"  {c['name']} {c['state']}{fault} {counters}", _BAD_STATES.get(c["state"], _YELLOW))
        tele = abnormal_counters(health.get("telemetry", {}))
        if tele:
            add("  telemetry " + " ".join(f"{k}={v}" for k, v in tele.items()), _YELLOW)
    for e in list(events)[-3:]:
        clock = time.strftime("%H:%M:%S", time.localtime(e["stamp_ns"] / 1e9))
        add(f"{clock} {e['kind']}: {e['message']}",
            {"error": _RED, "warning": _YELLOW}.get(e.get("severity", "info"), ""))
    return [f"{c}{t}{_RESET}" if color and c else t for t, c in lines]


def cmd_watch(args: argparse.Namespace, out: TextIO) -> int:
    """Live compact view (80 columns) of state, ranges, health and the last events; Ctrl-C (or --duration) ends it."""
    import json

    latest: dict[str, dict[str, Any]] = {}
    events: list[dict[str, Any]] = []
    lock = threading.Lock()
    prefix = f"robot/{args.robot_id}/"

    def on_sample(sample: Any) -> None:
        topic = str(sample.key_expr).removeprefix(prefix)
        try:
            body = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if not isinstance(body, dict):
            return
        with lock:
            if topic == "events":
                events.append(body)
                del events[:-3]
            else:
                latest[topic] = body

    tty = out.isatty()

    def body(session: Any) -> int:
        subs = [session.declare_subscriber(prefix + t, on_sample) for t in ("state", "health", "sensors/ultrasonic", "events")]
        deadline = None if args.duration is None else time.monotonic() + args.duration
        ever = False
        try:
            while deadline is None or time.monotonic() < deadline:
                with lock:
                    state, health, us = latest.get("state"), latest.get("health"), latest.get("sensors/ultrasonic")
                    recent = list(events)
                ever = ever or state is not None
                if state is None and health is None:
                    lines = [_fit(f"waiting for {prefix}state via {', '.join(args.connect)} ...", WATCH_WIDTH)]
                else:
                    lines = format_watch(state, health, us, recent, time.time_ns(), stale_after=args.stale_after,
                                         color=tty and not args.no_color)
                frame = "\n".join(lines)
                if tty:
                    out.write("\x1b[H\x1b[2J" + frame + "\n")
                else:
                    out.write(frame + "\n\n")
                out.flush()
                time.sleep(args.refresh)
        except KeyboardInterrupt:
            pass
        finally:
            for s in subs:
                s.undeclare()
        if not ever:
            print(f"no state from robot/{args.robot_id} received", file=sys.stderr)
            return EXIT_NO_ANSWER
        return EXIT_OK

    return _with_session(args, body)


def _command(args: argparse.Namespace, out: TextIO, name: str, payload: dict[str, Any]) -> int:
    from robotd.service.zenoh_link import send_command

    def body(session: Any) -> int:
        reply = send_command(session, args.robot_id, name, payload, timeout=args.timeout)
        if reply is None:
            raise _Failure(
                EXIT_NO_ANSWER,
                f"no reply from robot/{args.robot_id}/cmd/{name} within {args.timeout:g} s: is robotd running"
                " with that robot id and zenoh.commands_enabled, and is your user one of its operators?",
            )
        text = f"{name}: {reply.status} ({reply.reason})"
        if reply.goal is not None:
            g = reply.goal
            text += f" - goal ({g.x:.2f}, {g.y:.2f}) +-{g.tolerance:.2f} m"
        print(text, file=out if reply.status == "accepted" else sys.stderr)
        return EXIT_OK if reply.status == "accepted" else EXIT_REJECTED

    return _with_session(args, body)


def cmd_goal(args: argparse.Namespace, out: TextIO) -> int:
    payload: dict[str, Any] = {"x": args.x, "y": args.y}
    if args.yaw is not None:
        payload["yaw"] = args.yaw
    if args.tolerance is not None:
        payload["tolerance"] = args.tolerance
    if not all(math.isfinite(v) for v in payload.values()):
        raise _Failure(EXIT_USAGE, "goal values must be finite numbers")
    return _command(args, out, "goal", payload)


def _simple(name: str) -> Callable[[argparse.Namespace, TextIO], int]:
    def run(args: argparse.Namespace, out: TextIO) -> int:
        return _command(args, out, name, {"reason": args.reason} if args.reason else {})

    return run


# --------------------------------------------------------------------------- jog
JOG_PERIOD_S = 0.1  #: robotctl repeats the jog this often [s]
JOG_HOLD_S = 0.3  #: each jog holds this long on the robot [s] (dead man: at most 0.5)
KEYS = "w/s: faster/slower  a/d: turn left/right  space: halt  q: quit"


def _keyboard_twist(key: str, v: float, omega: float, dv: float, dw: float) -> tuple[float, float] | None:
    """The twist after a key press (None: quit)."""
    if key in ("q", "\x03", "\x1b"):
        return None
    if key == " ":
        return 0.0, 0.0
    steps = {"w": (dv, 0.0), "s": (-dv, 0.0), "a": (0.0, dw), "d": (0.0, -dw)}
    sv, sw = steps.get(key, (0.0, 0.0))
    return round(v + sv, 6), round(omega + sw, 6)


def cmd_jog(args: argparse.Namespace, out: TextIO) -> int:
    """Send cmd/jog every 0.1 s: a fixed twist for --for seconds, or from the keyboard (--keyboard)."""
    from robotd.service.zenoh_link import send_command

    if args.keyboard == (args.v is not None):
        raise _Failure(EXIT_USAGE, "give either --v V (with --for S) or --keyboard")
    if args.v is not None and not all(math.isfinite(x) for x in (args.v, args.omega)):
        raise _Failure(EXIT_USAGE, "--v and --omega must be finite numbers")

    def send(session: Any, v: float, omega: float, hold: float = JOG_HOLD_S) -> Any:
        return send_command(session, args.robot_id, "jog", {"v": v, "omega": omega, "hold": hold},
                            timeout=args.timeout)

    def body(session: Any) -> int:
        last_reason = None
        moving = False
        v, omega = (0.0, 0.0) if args.keyboard else (args.v, args.omega)
        deadline = None if args.keyboard else time.monotonic() + args.for_s
        keys = _Keys() if args.keyboard else None
        if keys is not None:
            print(KEYS, file=out, flush=True)
        try:
            while deadline is None or time.monotonic() < deadline:
                t0 = time.monotonic()
                if keys is not None:
                    for key in keys.read(0.0):
                        twist = _keyboard_twist(key, v, omega, args.step_v, args.step_omega)
                        if twist is None:
                            return EXIT_OK
                        v, omega = twist
                reply = send(session, v, omega)
                if reply is None:
                    raise _Failure(EXIT_NO_ANSWER, f"no reply from robot/{args.robot_id}/cmd/jog within {args.timeout:g} s")
                if reply.reason != last_reason:
                    last_reason = reply.reason
                    print(f"jog: {reply.status} ({reply.reason})", file=out if reply.status == "accepted" else sys.stderr,
                          flush=True)
                if reply.status != "accepted":  # goal active, e-stop: nothing to repeat
                    return EXIT_REJECTED
                moving = True
                time.sleep(max(0.0, JOG_PERIOD_S - (time.monotonic() - t0)))
        except KeyboardInterrupt:
            pass
        finally:
            if keys is not None:
                keys.close()
            if moving:
                send(session, 0.0, 0.0, 0.1)  # halt now rather than at the dead-man timeout
        return EXIT_OK

    return _with_session(args, body)


class _Keys:
    """The terminal in cbreak mode: single key presses without Enter (restored by close())."""

    def __init__(self) -> None:
        import termios
        import tty

        if not sys.stdin.isatty():
            raise _Failure(EXIT_USAGE, "--keyboard needs a terminal on stdin")
        self._fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)

    def read(self, timeout: float) -> list[str]:
        import select

        keys = []
        while select.select([self._fd], [], [], timeout)[0]:
            keys.append(os.read(self._fd, 1).decode(errors="replace"))
            timeout = 0.0
        return keys

    def close(self) -> None:
        import termios

        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)


# --------------------------------------------------------------------------- foxglove
def cmd_foxglove(args: argparse.Namespace, out: TextIO) -> int:
    """Serve the robot's live telemetry to Foxglove: zenoh subscription -> Foxglove WebSocket server."""
    from robotd.telemetry.foxglove_live import FoxgloveBridge, start_server, zenoh_subscriber

    def body(session: Any) -> int:
        bridge = FoxgloveBridge(args.robot_id)
        try:
            server = start_server(bridge, args.host, args.port)
        except Exception as exc:  # foxglove-sdk raises its own error when the port is taken
            raise _Failure(EXIT_USAGE, f"cannot listen on {args.host}:{args.port}: {exc}") from exc
        sub = zenoh_subscriber(session, bridge)
        print(f"serving robot/{args.robot_id} to Foxglove on ws://{args.host}:{server.port}"
              " (open connection: Foxglove WebSocket); Ctrl-C stops", file=out, flush=True)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        try:
            while deadline is None or time.monotonic() < deadline:
                time.sleep(0.1 if deadline is None else min(0.1, max(0.0, deadline - time.monotonic())))
        except KeyboardInterrupt:
            pass
        finally:
            sub.undeclare()
            server.stop()
        print(f"foxglove: {bridge.counters['logged']} messages forwarded", file=out)
        return EXIT_OK

    return _with_session(args, body)


# --------------------------------------------------------------------------- plot
def obstacle_outline(o: dict[str, Any], points: int = 120) -> np.ndarray:
    """(points, 2) outline of a superquadric obstacle message (eq 11) [m]."""
    t = np.linspace(0.0, 2.0 * np.pi, points)
    c, s = np.cos(t), np.sin(t)
    local = np.stack(
        [o["h1"] * np.sign(c) * np.abs(c) ** (1.0 / o["m"]), o["h2"] * np.sign(s) * np.abs(s) ** (1.0 / o["n"])],
        axis=1,
    )
    cy, sy = math.cos(o["yaw"]), math.sin(o["yaw"])
    return local @ np.array([[cy, sy], [-sy, cy]]) + np.array([o["x"], o["y"]])


def cmd_plot(args: argparse.Namespace, out: TextIO) -> int:
    """Draw a recorded run: obstacles, global path, driven trajectory, start and goal."""
    from robotd.service.recorder import iter_recording

    states: list[dict[str, Any]] = []
    last_obstacles: dict[str, Any] | None = None
    first_obstacles: dict[str, Any] | None = None
    plans: list[list[list[float]]] = []
    try:
        for rec in iter_recording(args.file, topics=["state", "obstacles", "plan"]):
            if args.robot_id_filter and rec.message.get("robot_id") != args.robot_id_filter:
                continue
            if rec.topic == "state":
                states.append(rec.message)
            elif rec.topic == "obstacles":
                first_obstacles = first_obstacles or rec.message
                last_obstacles = rec.message
            elif rec.message.get("global_path") and (not plans or plans[-1] != rec.message["global_path"]):
                plans.append(rec.message["global_path"])
    except FileNotFoundError as exc:
        raise _Failure(EXIT_USAGE, f"{args.file}: no such file") from exc
    except Exception as exc:  # mcap raises its own errors for truncated or foreign files
        raise _Failure(EXIT_USAGE, f"{args.file}: not a readable MCAP recording ({type(exc).__name__}: {exc})") from exc
    if not states:
        raise _Failure(EXIT_NO_ANSWER, f"{args.file}: no state messages to plot")

    try:
        import matplotlib
    except ImportError as exc:  # an extra, not installed on the robot
        raise _Failure(EXIT_USAGE, "robotctl plot needs matplotlib: pip install 'robotd[plot]'") from exc

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    xy = np.array([[s["pose"]["x"], s["pose"]["y"]] for s in states])
    driven = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    duration = (states[-1]["stamp_ns"] - states[0]["stamp_ns"]) / 1e9
    fig, ax = plt.subplots(figsize=(8, 8), dpi=args.dpi)
    if first_obstacles is not None and first_obstacles is not last_obstacles:
        for o in first_obstacles["obstacles"]:
            ax.add_patch(Polygon(obstacle_outline(o), closed=True, fc="none", ec="0.6", ls=":", lw=0.8))
    n_obstacles = 0
    if last_obstacles is not None:
        n_obstacles = len(last_obstacles["obstacles"])
        for i, o in enumerate(last_obstacles["obstacles"]):
            ax.add_patch(
                Polygon(obstacle_outline(o), closed=True, fc="0.75", ec="0.3", label="obstacles" if i == 0 else None)
            )
    for i, path in enumerate(plans[:-1]):
        p = np.asarray(path)
        ax.plot(p[:, 0], p[:, 1], color="tab:orange", lw=0.8, alpha=0.35, label="earlier global paths" if i == 0 else None)
    if plans:
        p = np.asarray(plans[-1])
        ax.plot(p[:, 0], p[:, 1], "--o", color="tab:orange", ms=3, lw=1.5, label="global path")
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=2, label="driven trajectory")
    ax.plot(*xy[0], "s", color="tab:green", ms=8, label="start")
    goals = [s["goal"] for s in states if s.get("goal")]
    if goals:
        g = goals[-1]
        ax.plot(g["x"], g["y"], "*", color="tab:red", ms=14, label="goal")
        ax.add_patch(Circle((g["x"], g["y"]), g["tolerance"], fc="none", ec="tab:red", ls="--"))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(
        f"{Path(args.file).name}: {states[0]['robot_id']}, {duration:.1f} s, {driven:.2f} m driven,"
        f" final mode {states[-1]['mode']}",
        fontsize=9,
    )
    fig.tight_layout()
    try:
        fig.savefig(args.output)
    except OSError as exc:
        raise _Failure(EXIT_USAGE, f"cannot write {args.output}: {exc.strerror}") from exc
    finally:
        plt.close(fig)
    print(
        f"wrote {args.output}: {len(states)} states over {duration:.1f} s, {driven:.2f} m driven,"
        f" {n_obstacles} obstacles, {len(plans)} global path(s)",
        file=out,
    )
    return EXIT_OK


def cmd_recover(args: argparse.Namespace, out: TextIO) -> int:
    """Rewrite a recording cut short (robotd killed) as a complete, indexed MCAP file."""
    from robotd.service.recorder import recover_recording

    dst = args.output or args.file.with_name(args.file.stem + "-recovered.mcap")
    if dst.resolve() == args.file.resolve():
        raise _Failure(EXIT_USAGE, "the output must be another file")
    try:
        rec = recover_recording(args.file, dst)
    except FileNotFoundError as exc:
        raise _Failure(EXIT_USAGE, f"{args.file}: no such file") from exc
    except (OSError, ValueError) as exc:
        raise _Failure(EXIT_USAGE, str(exc)) from exc
    state = "complete" if rec.complete else "cut short: copied up to the last whole record"
    print(f"wrote {dst}: {rec.messages} messages on {rec.channels} channels, {rec.metadata} metadata ({state})",
          file=out)
    return EXIT_OK


# --------------------------------------------------------------------------- CLI
def _robot_id(value: str) -> str:
    if not valid_robot_id(value):
        raise argparse.ArgumentTypeError(f"{value!r} is not a robot id (letters, digits, _ and -)")
    return value


def _positive(value: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{value!r} is not a positive number")
    return v


def _connection_options(parser: argparse.ArgumentParser, *, sub: bool) -> None:
    """The connection options, accepted before and after the sub-command.

    On a sub-command's parser the defaults are SUPPRESS, so a value given before the sub-command is
    kept unless it is given again after it (then the later one wins).
    """

    def d(value: Any) -> Any:
        return argparse.SUPPRESS if sub else value

    parser.add_argument(
        "--connect", action="append", metavar="ENDPOINT", default=d(None),
        help=f"zenoh endpoint of the robot or a router (repeatable; default $ROBOTCTL_CONNECT, comma-separated, "
        f"else {DEFAULT_LISTEN})",
    )
    parser.add_argument("--robot-id", type=_robot_id, metavar="ID",
                        default=d(os.environ.get("ROBOTCTL_ROBOT_ID", "robot1")),
                        help="robot whose robot/<ID>/ keys to use (default $ROBOTCTL_ROBOT_ID, else robot1)")
    parser.add_argument("--user", default=d(os.environ.get("ROBOTCTL_USER")),
                        help="zenoh user name (default $ROBOTCTL_USER, else none: no authentication)")
    pw = parser.add_mutually_exclusive_group()
    pw.add_argument("--password", default=d(None),
                    help="zenoh password (visible to other users: prefer --password-file or $ROBOTCTL_PASSWORD, "
                    "the default with --user)")
    pw.add_argument("--password-file", type=Path, default=d(None), metavar="FILE",
                    help="file whose first line is the password (default: none)")
    parser.add_argument("--timeout", type=_positive, default=d(2.0), metavar="S",
                        help="seconds to wait for an answer (default 2)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robotctl", description=__doc__.splitlines()[0],
        epilog="Connection options go before or after the command. Exit status: 0 done, 1 rejected by the robot, "
        "2 bad usage or file, 3 no answer.",
    )
    parser.add_argument("--version", action="version", version=f"robotctl {__version__}")
    _connection_options(parser, sub=False)
    conn = argparse.ArgumentParser(add_help=False)
    _connection_options(conn, sub=True)

    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("status", parents=[conn], help="print the robot's state and health once")
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("watch", parents=[conn],
                       help="live 80-column view: pose, speed, mode, ranges, abnormal counters, last events (Ctrl-C exits)")
    p.add_argument("--refresh", type=_positive, default=0.2, metavar="S", help="seconds between redraws (default 0.2)")
    p.add_argument("--duration", type=_positive, default=None, metavar="S",
                   help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--stale-after", type=_positive, default=1.0, metavar="S",
                   help="mark state older than this STALE (default 1.0 s)")
    p.add_argument("--no-color", action="store_true", default=bool(os.environ.get("NO_COLOR")),
                   help="no highlighting (default: highlight on a terminal unless $NO_COLOR is set)")
    p.set_defaults(func=cmd_watch)
    p = sub.add_parser("goal", parents=[conn], help="drive to X Y [m] in the odom frame")
    p.add_argument("x", type=float, help="goal x [m]")
    p.add_argument("y", type=float, help="goal y [m]")
    p.add_argument("--yaw", type=float, help="final heading [rad] (default: any)")
    p.add_argument("--tolerance", type=float, help="arrival radius [m] (default: the robot's goal_policy)")
    p.set_defaults(func=cmd_goal)
    for name, text in (
        ("stop", "brake to a stop and drop the goal"),
        ("resume", "release a latched e-stop"),
        ("estop", "emergency stop (latched until resume)"),
    ):
        assert name in COMMANDS
        p = sub.add_parser(name, parents=[conn], help=text)
        p.add_argument("--reason", default="", help="free text for the robot's log (default: empty)")
        p.set_defaults(func=_simple(name))
    p = sub.add_parser("plot", help="draw a recorded run (MCAP) to a PNG (needs the 'plot' extra: matplotlib)")
    p.add_argument("file", type=Path, help="MCAP file written by robotd (--record or [recording])")
    p.add_argument("-o", "--output", type=Path, required=True, help="PNG to write (required)")
    p.add_argument("--robot-id", dest="robot_id_filter", type=_robot_id, default=None, metavar="ID",
                   help="only this robot (default: every robot in the file)")
    p.add_argument("--dpi", type=int, default=100, help="image resolution (default 100)")
    p.set_defaults(func=cmd_plot)
    p = sub.add_parser("recover", help="rewrite a recording cut short (robotd killed) as a complete MCAP file")
    p.add_argument("file", type=Path, help="the MCAP file left by a crashed robotd")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="file to write (default: FILE's name with -recovered.mcap)")
    p.set_defaults(func=cmd_recover)
    p = sub.add_parser("jog", parents=[conn],
                       help="drive a body twist by hand through the robot's safety filter (commissioning)",
                       description="Repeats cmd/jog every 0.1 s; the robot brakes 0.3 s (at most 0.5 s) after the "
                       "last one arrives. Refused while a goal is driven or an e-stop holds.")
    p.add_argument("--v", type=float, default=None, metavar="M_S", help="forward speed [m/s] (default: --keyboard)")
    p.add_argument("--omega", type=float, default=0.0, metavar="RAD_S",
                   help="yaw rate [rad/s], counter-clockwise positive (default 0)")
    p.add_argument("--for", dest="for_s", type=_positive, default=2.0, metavar="S",
                   help="with --v: drive this long, then halt (default 2 s)")
    p.add_argument("--keyboard", action="store_true", help=f"steer from the keyboard ({KEYS}) (default: off)")
    p.add_argument("--step-v", type=_positive, default=0.05, metavar="M_S", help="keyboard speed step (default 0.05 m/s)")
    p.add_argument("--step-omega", type=_positive, default=0.1, metavar="RAD_S",
                   help="keyboard yaw-rate step (default 0.1 rad/s)")
    p.set_defaults(func=cmd_jog)
    p = sub.add_parser("foxglove", parents=[conn],
                       help="serve the live telemetry to Foxglove (zenoh -> WebSocket ws://HOST:PORT)")
    p.add_argument("--host", default=os.environ.get("ROBOTCTL_FOXGLOVE_HOST", "127.0.0.1"),
                   help="address to listen on (default $ROBOTCTL_FOXGLOVE_HOST, else 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=int(os.environ.get("ROBOTCTL_FOXGLOVE_PORT", "8765")),
                   help="TCP port (default $ROBOTCTL_FOXGLOVE_PORT, else 8765; 0: any free port)")
    p.add_argument("--duration", type=_positive, default=None, metavar="S",
                   help="stop after this many seconds (default: until Ctrl-C)")
    p.set_defaults(func=cmd_foxglove)
    return parser


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = sys.stdout if out is None else out
    if not args.connect:
        args.connect = os.environ.get("ROBOTCTL_CONNECT", DEFAULT_LISTEN).split(",")
    try:
        return int(args.func(args, out))
    except _Failure as exc:
        print(f"robotctl: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
