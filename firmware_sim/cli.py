"""`firmware-sim`: the robot's whole twin (SimRig) for one scenario, as its own process.

Runs until SIGTERM or SIGINT (or --duration), then stops every part and exits 0 within about a
second. On start it prints one JSON line on stdout saying where its ptys and camera stream are
(and writes the same document to --ports-file); on exit a JSON summary line (ground truth).
Logs go to stderr, one line per event. Exit status: 0 after a clean run, 2 for bad arguments,
configuration, scenario or fault specs, 1 when the rig cannot start (e.g. no such CAN interface).
See docs/firmware-sim.md.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can
from pydantic import ValidationError

from firmware_sim.odrive import MotorsSection
from firmware_sim.rig import FaultError, RigConfigError, SimRig, SimRigConfig, load_robotd_sections, parse_fault
from firmware_sim.world import ScenarioError
from firmware_sim.world.random_field import resolve_scenario

log = logging.getLogger("firmware_sim.cli")

#: the CAN bus of a standalone twin without --config: the bench rig's vcan0
STANDALONE_MOTORS = MotorsSection(interface="socketcan", channel="vcan0")
SUMMARY_SCHEMA = "firmware-sim/summary/1"


def _version() -> str:
    """The installed distribution's version (robotd/__init__.py, the one source), without importing robotd."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("robotd")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="firmware-sim",
        description="Run the robot's twin (ODrive CAN motors, pty ultrasonic sensors, MJPEG camera, "
        "world physics) for one scenario until SIGTERM/SIGINT.",
    )
    p.add_argument("--version", action="version", version=f"firmware-sim {_version()}")
    p.add_argument("--scenario", required=True, metavar="NAME|PATH|random:SEED:DENSITY",
                   help="a shipped scenario (env1, env2, env3, u_trap, ...), a scenario TOML file, or a random field")
    p.add_argument("--config", metavar="ROBOTD_TOML",
                   help="a robotd config: its [motors], [ultrasonic], [camera] and [planning.robot] sections shape the twin "
                   "(node ids, gear ratio, wheel radius, sensor mounts, camera model, footprint); other keys are ignored")
    p.add_argument("--can-interface", metavar="IFACE",
                   help="python-can interface of the twin's bus (default: [motors] interface, else socketcan)")
    p.add_argument("--can-channel", metavar="CHANNEL",
                   help="channel of the twin's bus (default: [motors] channel, else vcan0)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="seeds the world's disturbance, sensor noise, frame loss and camera noise (default 0)")
    p.add_argument("--camera-port", type=int, default=0, metavar="P",
                   help="MJPEG port on 127.0.0.1 (default 0: the OS picks one; see the ports line)")
    p.add_argument("--camera-fps", type=float, default=10.0, metavar="F", help="camera frames per second (default 10)")
    p.add_argument("--no-camera", action="store_true", help="do not render or serve the camera")
    p.add_argument("--heartbeat-period", type=float, default=0.1, metavar="S",
                   help="the axes' heartbeat interval, as ODrive's can.heartbeat_rate_ms (default 0.1 s)")
    p.add_argument("--encoder-period", type=float, default=0.01, metavar="S",
                   help="the axes' encoder-estimate interval, as ODrive's can.encoder_rate_ms (default 0.01 s)")
    p.add_argument("--axis-watchdog", type=float, default=0.5, metavar="S",
                   help="the axes' watchdog, as ODrive's axis.config.watchdog_timeout (default 0.5 s; 0: off)")
    p.add_argument("--tick-period", type=float, default=0.01, metavar="S",
                   help="the twin's one clock: the ODrive twin's tick, which steps the world (default 0.01 s; at most 0.05)")
    p.add_argument("--ultrasonic-rate", type=float, default=10.0, metavar="HZ",
                   help="frames per second per ultrasonic sensor (default 10, the A02YYUW's ~10 Hz; at most 50)")
    p.add_argument("--ports-file", metavar="FILE",
                   help="also write the ports document as JSON to FILE (atomically; removed on exit)")
    p.add_argument("--link-dir", metavar="DIR",
                   help="also publish each sensor's pty as the symlink DIR/<sensor name> (e.g. /run/firmware-sim)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="a fault, KIND[:TARGET][=VALUE][@START[-END]], repeatable; e.g. can_loss:rx=0.3, "
                   "can_silent:left@5-10, motor_error:right@3, serial_garbage:front_left=0.5, "
                   "serial_stop:left@2-4, serial_stick:all=800, camera=frozen@6")
    p.add_argument("--duration", type=float, metavar="S", help="stop by itself after S seconds")
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def _config_from(args: argparse.Namespace) -> SimRigConfig:
    sections: dict[str, Any] = load_robotd_sections(args.config) if args.config else {"motors": STANDALONE_MOTORS}
    options = {
        "can_interface": args.can_interface,
        "can_channel": args.can_channel,
        "seed": args.seed,
        "camera_enabled": sections.pop("camera_enabled", True) and not args.no_camera,
        "camera_port": args.camera_port,
        "camera_fps": args.camera_fps,
        "link_dir": args.link_dir,
        "heartbeat_period": args.heartbeat_period,
        "encoder_period": args.encoder_period,
        "axis_watchdog": args.axis_watchdog,
        "tick_period": args.tick_period,
        "ultrasonic_rate_hz": args.ultrasonic_rate,
    }
    try:
        return SimRigConfig(**sections, **options)
    except ValidationError as exc:
        problems = "; ".join(
            f"--{str(err['loc'][0]).replace('_', '-')}: {err['msg']}" for err in exc.errors() if err["loc"]
        )
        raise RigConfigError(problems or str(exc)) from None


def write_json_atomically(path: Path, document: dict[str, Any]) -> None:
    """Write `document` to `path` so that a reader never sees a partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(document, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _emit(document: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(document) + "\n")
    sys.stdout.flush()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    logging.basicConfig(
        level=args.log_level, stream=sys.stderr, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    try:
        scenario = resolve_scenario(args.scenario)
        config = _config_from(args)
        faults = [parse_fault(text) for text in args.fault]
        rig = SimRig(scenario, config, faults=faults)
    except (ScenarioError, RigConfigError, FaultError, ValueError) as exc:
        log.error("%s", exc)
        return 2

    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("%s: stopping", signal.Signals(signum).name)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    ports_file = Path(args.ports_file) if args.ports_file else None
    try:
        try:
            rig.start()
        except (can.CanError, OSError, ValueError, ImportError) as exc:  # python-can's ways to say "no such bus"
            log.error("cannot start the rig on %s:%s: %s", config.bus_interface, config.bus_channel, exc)
            return 1
        try:
            document = rig.ports()
            if ports_file is not None:
                write_json_atomically(ports_file, document)
                log.info("ports written to %s", ports_file)
            _emit(document)
            stop.wait(args.duration)
        finally:
            rig.stop()
            if ports_file is not None:
                ports_file.unlink(missing_ok=True)
        _emit({"schema": SUMMARY_SCHEMA, "scenario": scenario.name, **rig.truth().as_dict(),
               "faults": [{"time": t, "fault": text, "on": on} for t, text, on in rig.fault_log]})
        return 0
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
