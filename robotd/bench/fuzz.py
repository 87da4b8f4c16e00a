"""robotd-bench fuzz: mutation- and generation-based inputs for the parsers that face the outside.

Targets (each with its documented error types; any other exception is a crash):

  odrive_decoder    hal.motors.odrive_protocol.decode(can.Message)         MalformedFrame
  odrive_driver     OdriveCanMotors' receive path (_handle_frame), then state()   (none: it counts)
  a02yyuw_parser    hal.ultrasonic.frame.FrameParser.feed(chunks)         (none)
  a02yyuw_port      hal.ultrasonic UltrasonicPort.feed (parser + plausibility checks)   (none)
  command_validator robotd.service.commands.validate_command(name, body, policy)   (none: a Decision)
  config_loader     tomllib + robotd.service.config.parse_config           TOMLDecodeError, ConfigError

Per input the target reports what it accepted; the record counts
  crashes              exceptions other than the documented ones (the first few are listed),
  hangs                inputs that used more than --hang-limit seconds of CPU time (interrupted
                       by SIGPROF; CPU time, so a loaded machine shows no false hangs),
  accepted_nonfinite   accepted results that carry inf / NaN,
  accepted_implausible accepted results that are finite but impossible (per target, see the
                       checks below: e.g. a range reading that is not the distance the sensor sent).

Inputs are deterministic for a seed: half are mutations of valid inputs (bit flips, byte
changes to interesting values, insertions, deletions, truncation, splicing; for structured
inputs: values replaced by interesting values), half are generated from the format's grammar
with random field values. The JSON written by --json is the list of records.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import random
import signal
import struct
import sys
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from types import FrameType
from typing import Any

_NONFINITE = (math.inf, -math.inf, math.nan)
_INTERESTING_FLOATS = (0.0, -0.0, 1e-45, 1e38, 3.4e38, -3.4e38, 1e308, -1e308, 0.5, -1.0, 1e9, *_NONFINITE)
_INTERESTING_INTS = (0, 1, -1, 2, 7, 8, 0x7F, 0x80, 0xFF, 0x100, 0xFFFF, 0x7FFFFFFF, 0xFFFFFFFF, -(2**31), 2**63, 10**9)
_INTERESTING_BYTES = (0x00, 0x01, 0x7F, 0x80, 0xFE, 0xFF)


class Hang(Exception):
    """Raised by the SIGPROF handler when one input uses more CPU time than the hang limit."""


@dataclass
class Record:
    """One target's figures (the JSON record)."""

    parser: str
    inputs: int = 0
    crashes: int = 0
    hangs: int = 0
    accepted_nonfinite: int = 0
    accepted_implausible: int = 0
    accepted: int = 0
    rejected: int = 0
    seconds: float = 0.0
    hang_limit_s: float = 0.0
    seed: int = 0
    implausible_kinds: dict[str, int] = field(default_factory=dict)
    examples: list[str] = field(default_factory=list)


class Outcome:
    """What a target says about one input."""

    REJECTED = "rejected"
    ACCEPTED = "accepted"
    NONFINITE = "nonfinite"
    IMPLAUSIBLE = "implausible"


Target = Callable[[Any], "str | tuple[str, ...]"]
Inputs = Callable[[random.Random, int], Iterator[Any]]


# ---------------------------------------------------------------------------- mutation helpers
def mutate_bytes(rng: random.Random, data: bytes, max_ops: int = 4) -> bytes:
    """A few random byte-level edits of data."""
    b = bytearray(data)
    for _ in range(rng.randint(1, max_ops)):
        op = rng.randrange(7)
        if op == 0 and b:
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1 and b:
            b[rng.randrange(len(b))] = rng.choice(_INTERESTING_BYTES)
        elif op == 2:
            b.insert(rng.randint(0, len(b)), rng.randrange(256))
        elif op == 3 and b:
            del b[rng.randrange(len(b))]
        elif op == 4 and b:
            del b[rng.randint(0, len(b) - 1):]
        elif op == 5 and b:
            i = rng.randrange(len(b))
            b[i] = (b[i] + rng.choice((1, -1, 16, -16))) & 0xFF
        elif op == 6 and len(b) > 1:
            i, j = sorted(rng.sample(range(len(b)), 2))
            b[i:j] = b[i:j] * rng.randint(0, 3)
    return bytes(b)


def interesting_value(rng: random.Random) -> Any:
    kind = rng.randrange(8)
    if kind == 0:
        return rng.choice(_INTERESTING_FLOATS)
    if kind == 1:
        return rng.choice(_INTERESTING_INTS)
    if kind == 2:
        return rng.choice(("", "x" * rng.randint(1, 300), "inf", "nan", "Infinity", "-1", "1e999", "\x00", "é"))
    if kind == 3:
        return rng.choice((True, False, None))
    if kind == 4:
        return [interesting_value(rng) for _ in range(rng.randint(0, 3))]
    if kind == 5:
        return {rng.choice(("x", "y", "a", "reason", "tolerance")): interesting_value(rng)}
    if kind == 6:
        return rng.uniform(-1e3, 1e3)
    return rng.randint(-1000, 1000)


def mutate_tree(rng: random.Random, tree: Any, max_ops: int = 3) -> Any:
    """A copy of a JSON/TOML-like tree with a few leaves replaced, keys added or removed."""
    tree = json.loads(json.dumps(tree))
    for _ in range(rng.randint(1, max_ops)):
        node = tree
        path: list[Any] = []
        while isinstance(node, (dict, list)) and node and rng.random() < 0.8:
            key = rng.choice(list(node)) if isinstance(node, dict) else rng.randrange(len(node))
            path.append((node, key))
            node = node[key]
        if not path:
            if isinstance(tree, dict):
                tree[rng.choice(("extra", "x", "inf"))] = interesting_value(rng)
            continue
        parent, key = path[-1]
        op = rng.randrange(4)
        if op == 0 and isinstance(parent, dict):
            del parent[key]
        elif op == 1 and isinstance(parent, dict):
            parent[f"{key}_x"] = interesting_value(rng)
        else:
            parent[key] = interesting_value(rng)
    return tree


def _finite_tree(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite_tree(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite_tree(v) for v in value)
    return True


def _paths(value: Any, bad: Callable[[Any], bool], prefix: str = "") -> list[str]:
    """Dotted paths of the leaves of a tree for which bad(leaf) holds, with the leaf's value."""
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _paths(v, bad, f"{prefix}{k}.")]
    if isinstance(value, (list, tuple)):
        return [p for i, v in enumerate(value) for p in _paths(v, bad, f"{prefix}{i}.")]
    return [f"{prefix[:-1]} = {value!r}"] if bad(value) else []


def _max_magnitude(value: Any) -> float:
    if isinstance(value, bool):
        return 0.0
    if isinstance(value, (int, float)):
        return abs(float(value)) if math.isfinite(float(value)) else 0.0
    if isinstance(value, dict):
        return max((_max_magnitude(v) for v in value.values()), default=0.0)
    if isinstance(value, (list, tuple)):
        return max((_max_magnitude(v) for v in value), default=0.0)
    return 0.0


# ---------------------------------------------------------------------------- ODrive CAN
_NODES = (0, 1)
_VEL_LIMIT_TURNS = 1000.0  # |velocity| beyond this [turns/s] is no wheel (about 1 km/s at the rim)
_POS_LIMIT_TURNS = 1e9


def _f32(x: float) -> float:
    """x as float32 can hold it (too large: inf of its sign)."""
    return x if not math.isfinite(x) or abs(x) <= 3.4e38 else math.copysign(math.inf, x)


def _odrive_frames(rng: random.Random, n: int) -> Iterator[Any]:
    import can

    from hal.motors import odrive_protocol as p

    valid = [
        p.encode(0, p.Heartbeat(0, int(p.AxisState.IDLE))),
        p.encode(1, p.Heartbeat(0x800, int(p.AxisState.CLOSED_LOOP_CONTROL))),
        p.encode(0, p.EncoderEstimates(12.5, -1.25)),
        p.encode(1, p.EncoderEstimates(-3.0, 0.75)),
        p.encode(0, p.BusVoltageCurrent(24.0, 1.5)),
    ]
    for k in range(n):
        if k % 2 == 0:
            base = rng.choice(valid)
            data = mutate_bytes(rng, bytes(base.data))[:8]
            can_id = base.arbitration_id if rng.random() < 0.7 else rng.randrange(0x800)
            if rng.random() < 0.2:  # a float field set to an interesting value
                data = struct.pack("<ff", *(_f32(rng.choice(_INTERESTING_FLOATS)) for _ in range(2)))
        else:
            node, cmd = rng.choice((*_NODES, rng.randrange(64))), rng.randrange(32)
            can_id = (node << 5) | cmd
            data = bytes(rng.randrange(256) for _ in range(rng.randint(0, 8)))
        extended = rng.random() < 0.03
        remote = rng.random() < 0.05
        error = rng.random() < 0.01
        yield can.Message(
            arbitration_id=can_id if not extended else rng.randrange(1 << 29),
            is_extended_id=extended,
            is_remote_frame=remote,
            is_error_frame=error,
            data=b"" if remote else data,
            dlc=rng.randint(0, 8) if remote else len(data),
        )


def _odrive_decoder_target() -> Target:
    from hal.motors import odrive_protocol as p

    def run(frame: Any) -> str:
        try:
            decoded = p.decode(frame)
        except p.MalformedFrame:
            return Outcome.REJECTED
        m = decoded.message
        values = [getattr(m, f) for f in getattr(m, "__slots__", ())]
        if not all(math.isfinite(v) for v in values if isinstance(v, float)):
            return Outcome.NONFINITE
        if isinstance(m, p.EncoderEstimates) and (
            abs(m.velocity) > _VEL_LIMIT_TURNS or abs(m.position) > _POS_LIMIT_TURNS
        ):
            return Outcome.IMPLAUSIBLE
        return Outcome.ACCEPTED

    return run


def _odrive_driver_target() -> Target:
    import numpy as np

    from hal.motors import MotorsConfig
    from hal.motors.odrive_can import OdriveCanMotors

    driver = OdriveCanMotors(MotorsConfig(interface="virtual", channel="robotd-fuzz", node_id_left=_NODES[0], node_id_right=_NODES[1]))
    handle = driver._handle_frame  # the receive path after the bus (no bus is opened)
    rim = np.asarray(driver.config.transmission.motor_to_rim_speed(_VEL_LIMIT_TURNS), dtype=float)
    limit = float(np.abs(rim).reshape(-1)[0])

    def run(frame: Any) -> str:
        before = driver.health.counters.copy()
        handle(frame)
        s = driver.state()
        values = [v for w in (s.left, s.right) for v in (w.position, w.velocity) if v is not None]
        if not all(math.isfinite(v) for v in values):
            return Outcome.NONFINITE
        changed = driver.health.counters - before
        if changed.get("encoder_frames") and any(
            abs(w.velocity) > limit for w in (s.left, s.right) if w.velocity is not None
        ):
            return Outcome.IMPLAUSIBLE
        dropped = any(k.startswith("malformed") or (k.endswith("_frames") and k != "encoder_frames") for k in changed)
        return Outcome.REJECTED if dropped else Outcome.ACCEPTED

    return run


# ---------------------------------------------------------------------------- A02YYUW
_TOLERANCE_M = 0.05  # a reading further than this from the distance sent is wrong


def _a02yyuw_streams(rng: random.Random, n: int) -> Iterator[Any]:
    from hal.ultrasonic.frame import encode_frame

    for k in range(n):
        truth = rng.randint(200, 4500)
        frames = b"".join(encode_frame(min(max(truth + rng.randint(-10, 10), 0), 0xFFFF)) for _ in range(8))
        if k % 2 == 0:
            data = mutate_bytes(rng, frames, max_ops=3)
        else:  # generated: random bytes with headers sprinkled in
            data = bytes(0xFF if rng.random() < 0.15 else rng.randrange(256) for _ in range(rng.randint(0, 64)))
        cuts = sorted(rng.sample(range(len(data) + 1), min(3, len(data) + 1)))
        chunks = [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]
        yield truth, chunks, k % 2 == 0


def _a02yyuw_parser_target() -> Target:
    from hal.ultrasonic.frame import FrameParser

    def run(item: Any) -> str | tuple[str, ...]:
        truth, chunks, mutated = item
        parser = FrameParser()
        out = [mm for c in chunks for mm in parser.feed(c)]
        if parser.pending > 3 or any(not 0 <= mm <= 0xFFFF for mm in out):
            return Outcome.IMPLAUSIBLE
        if mutated and any(abs(mm - truth) > 1000 * _TOLERANCE_M + 10 for mm in out):
            return Outcome.IMPLAUSIBLE  # a wrong distance passed the checksum
        return Outcome.ACCEPTED if out else Outcome.REJECTED

    return run


def _a02yyuw_port_target() -> Target:
    from hal.ultrasonic import UltrasonicPort, UltrasonicSensorConfig
    from hal.ultrasonic.frame import encode_frame
    from robotd.description import MountPose

    cfg = UltrasonicSensorConfig(name="fuzz", mount=MountPose(x=0.375, y=0.0, yaw=0.0), max_range=4.5)

    def run(item: Any) -> str | tuple[str, ...]:
        truth, chunks, mutated = item
        port = UltrasonicPort(cfg)
        t = 0.0
        for _ in range(4):  # the sensor's history before the corrupted stretch
            port.feed(encode_frame(truth), now=t)
            t += 0.1
        accepted = []
        for c in chunks:
            accepted += port.feed(c, now=t)
            t += 0.1
        for _ in range(2):  # and after it (a held reading is judged by the next one)
            accepted += port.feed(encode_frame(truth), now=t)
            t += 0.1
        if any(r.range_m is not None and not math.isfinite(r.range_m) for r in accepted):
            return Outcome.NONFINITE
        wrong = [r.raw_mm for r in accepted if r.range_m is not None and abs(r.raw_mm - truth) > 1000 * _TOLERANCE_M + 10]
        if mutated and wrong:
            side = "farther" if max(wrong) > truth else "closer"
            note = "unsafe side" if side == "farther" else "safe side: a step towards is passed at once"
            return Outcome.IMPLAUSIBLE, f"sent {truth} mm, accepted {wrong} mm: {side} ({note})", side
        return Outcome.ACCEPTED

    return run


# ---------------------------------------------------------------------------- commands
_VALID_COMMANDS: tuple[tuple[str, Any], ...] = (
    ("goal", {"x": 3.0, "y": 4.0}),
    ("goal", {"x": 3.0, "y": 4.0, "yaw": 1.0, "tolerance": 0.3}),
    ("stop", {}),
    ("stop", {"reason": "operator"}),
    ("resume", {}),
    ("estop", {"reason": "button"}),
)


def _command_inputs(rng: random.Random, n: int) -> Iterator[Any]:
    from robotd.service.messages import COMMANDS

    names = [*COMMANDS, "", "goal/x", "x" * 100, "GOAL"]
    for k in range(n):
        name, body = rng.choice(_VALID_COMMANDS)
        if k % 3 == 0:
            raw: Any = json.dumps(mutate_tree(rng, body), allow_nan=True)
        elif k % 3 == 1:
            raw = mutate_bytes(rng, json.dumps(body).encode(), max_ops=3)
        else:
            name = rng.choice(names)
            raw = rng.choice((
                None, "", b"\xff\xfe", "garbage", json.dumps(interesting_value(rng), allow_nan=True),
                '{"x": 1e999, "y": 0}', '{"x": NaN, "y": 0}', '{"x": "1", "y": "2"}', "[" * 2000,
            ))
        yield name, raw


def _command_target() -> Target:
    from robotd.service.commands import Decision, GoalPolicy, Workspace, validate_command

    policy = GoalPolicy(workspace=Workspace(x_min=0.0, x_max=30.0, y_min=0.0, y_max=30.0, margin=0.5))

    def run(item: Any) -> str | tuple[str, ...]:
        name, raw = item
        out = validate_command(name, raw, policy)
        if isinstance(out, Decision):
            return Outcome.REJECTED if not out.accepted else Outcome.ACCEPTED
        goal = getattr(out, "goal", None)
        if goal is not None:
            values = [goal.x, goal.y, goal.tolerance] + ([] if goal.yaw is None else [goal.yaw])
            if not all(math.isfinite(v) for v in values):
                return Outcome.NONFINITE
            if not policy.workspace.contains(goal.x, goal.y):
                return Outcome.IMPLAUSIBLE
        return Outcome.ACCEPTED

    return run


# ---------------------------------------------------------------------------- config
_IMPLAUSIBLE_MAGNITUDE = 1e9  # a configured number this large (a count, a time, a speed) is absurd
_TOML_VALUES = ("inf", "-inf", "nan", "+inf", "1e999", "1e9", '"inf"', '"1.5"', "-0.0", "0", "1e300", "2147483648")


def _config_inputs(rng: random.Random, n: int) -> Iterator[Any]:
    from pathlib import Path

    from robotd.service.config import parse_config

    text = (Path(__file__).resolve().parents[2] / "config.toml").read_text(encoding="utf-8")
    shipped = tomllib.loads(text)
    # every key with its default (the shipped file sets few): generation reaches all of them
    full = json.loads(json.dumps(parse_config(shipped).model_dump(mode="json", exclude_none=True)))
    lines = text.splitlines()
    for k in range(n):
        if k % 2 == 0:  # structured: a decoded table with values replaced, keys added or removed
            yield "tree", mutate_tree(rng, full if k % 4 == 0 else shipped, max_ops=2)
        elif k % 4 == 1:  # textual: lines of the TOML text mutated
            i = rng.randrange(len(lines))
            mutated = list(lines)
            if "=" in mutated[i] and rng.random() < 0.7:
                key = mutated[i].split("=", 1)[0]
                mutated[i] = f"{key}= {rng.choice(_TOML_VALUES)}"
            else:
                mutated[i] = mutate_bytes(rng, mutated[i].encode(), 2).decode("utf-8", "replace")
            yield "text", "\n".join(mutated)
        else:
            yield "text", mutate_bytes(rng, text.encode(), 6).decode("utf-8", "replace")


def _config_target() -> Target:
    from robotd.service.config import ConfigError, parse_config

    def run(item: Any) -> str | tuple[str, ...]:
        kind, value = item
        try:
            data = tomllib.loads(value) if kind == "text" else value
            cfg = parse_config(data)
        except (tomllib.TOMLDecodeError, ConfigError):
            return Outcome.REJECTED
        dumped = cfg.model_dump(mode="python")
        bad = _paths(dumped, lambda v: isinstance(v, float) and not math.isfinite(v))
        if bad:
            return Outcome.NONFINITE, f"config keys {bad}"
        huge = [p for p in _paths(dumped, lambda v: isinstance(v, (int, float)) and _max_magnitude(v) >= _IMPLAUSIBLE_MAGNITUDE)
                if not p.split(" = ")[0].endswith(("seed", "_size"))]  # byte sizes: bounded by their models
        if huge:
            return Outcome.IMPLAUSIBLE, f"config keys {huge}"
        return Outcome.ACCEPTED

    return run


TARGETS: dict[str, tuple[Callable[[], Target], Inputs]] = {
    "odrive_decoder": (_odrive_decoder_target, _odrive_frames),
    "odrive_driver": (_odrive_driver_target, _odrive_frames),
    "a02yyuw_parser": (_a02yyuw_parser_target, _a02yyuw_streams),
    "a02yyuw_port": (_a02yyuw_port_target, _a02yyuw_streams),
    "command_validator": (_command_target, _command_inputs),
    "config_loader": (_config_target, _config_inputs),
}


# ---------------------------------------------------------------------------- runner
@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Raise Hang if the body uses more than seconds of CPU time (ITIMER_PROF / SIGPROF: CPU time,
    not wall-clock time, so that a loaded machine that deschedules the process shows no false
    hangs; a parser that loops burns CPU; main thread only)."""
    if seconds <= 0 or not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum: int, frame: FrameType | None) -> None:
        raise Hang()

    old = signal.signal(signal.SIGPROF, on_alarm)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old)


def fuzz_target(name: str, count: int, seed: int = 0, hang_limit: float = 1.0, max_examples: int = 5) -> Record:
    """Run count inputs through one target; deterministic for (name, count, seed)."""
    make_target, make_inputs = TARGETS[name]
    target = make_target()
    rng = random.Random(f"{name}:{seed}")
    rec = Record(parser=name, hang_limit_s=hang_limit, seed=seed)
    shown = {"crash": 0, "hang": 0, "nonfinite": 0, "implausible": 0}  # examples kept per kind
    start = time.perf_counter()
    for item in make_inputs(rng, count):
        rec.inputs += 1
        try:
            with _time_limit(hang_limit):
                result = target(item)
        except Hang:
            rec.hangs += 1
            if shown["hang"] < max_examples:
                shown["hang"] += 1
                rec.examples.append(f"hang (input {rec.inputs - 1}): {item!r:.600}")
            continue
        except Exception as exc:  # anything not documented is a crash
            rec.crashes += 1
            if shown["crash"] < max_examples:
                shown["crash"] += 1
                rec.examples.append(f"crash {type(exc).__name__} (input {rec.inputs - 1}): {exc!s:.300} on {item!r:.600}")
            continue
        if isinstance(result, tuple):
            outcome, detail, kind = (*result, "", "")[:3]
        else:
            outcome, detail, kind = result, f"{item!r:.300}", ""
        if outcome == Outcome.REJECTED:
            rec.rejected += 1
        elif outcome == Outcome.ACCEPTED:
            rec.accepted += 1
        elif outcome == Outcome.NONFINITE:
            rec.accepted_nonfinite += 1
            if shown["nonfinite"] < max_examples:
                shown["nonfinite"] += 1
                rec.examples.append(f"accepted non-finite: {detail}")
        else:
            rec.accepted_implausible += 1
            if kind:
                rec.implausible_kinds[kind] = rec.implausible_kinds.get(kind, 0) + 1
            if shown["implausible"] < max_examples:
                shown["implausible"] += 1
                rec.examples.append(f"accepted implausible: {detail}")
    rec.seconds = round(time.perf_counter() - start, 3)
    return rec


def run(count: int, targets: list[str] | None = None, seed: int = 0, hang_limit: float = 1.0) -> list[Record]:
    return [fuzz_target(name, count, seed, hang_limit) for name in (targets or list(TARGETS))]


def _main(args: argparse.Namespace) -> int:
    records = []
    for name in args.parser or list(TARGETS):
        rec = fuzz_target(name, args.count, args.seed, args.hang_limit)
        records.append(rec)
        print(
            f"{rec.parser:18s} inputs {rec.inputs:7d}  crashes {rec.crashes}  hangs {rec.hangs}  "
            f"accepted_nonfinite {rec.accepted_nonfinite}  accepted_implausible {rec.accepted_implausible}  "
            f"(accepted {rec.accepted}, rejected {rec.rejected}; {rec.seconds:.1f} s)"
            + (f" implausible by kind {rec.implausible_kinds}" if rec.implausible_kinds else ""),
            flush=True,
        )
        for ex in rec.examples:
            print(f"    {ex}", flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump([asdict(r) for r in records], fh, indent=2)
        print(f"wrote {args.json}")
    return 0 if all(r.crashes == 0 and r.hangs == 0 and r.accepted_nonfinite == 0 for r in records) else 1


def register(sub: Any) -> None:
    p = sub.add_parser("fuzz", help="fuzz the CAN decoder and driver, the A02YYUW parser, commands and config")
    p.add_argument("--count", type=int, default=10_000, help="inputs per parser (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the input generators (default 0)")
    p.add_argument("--hang-limit", type=float, default=1.0, help="an input using more CPU time than this is a hang [s]")
    p.add_argument("--parser", action="append", choices=list(TARGETS), help="repeatable; default all")
    p.add_argument("--json", help="write the records to this file")
    p.set_defaults(func=_main)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="robotd-bench fuzz")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    ns = parser.parse_args(["fuzz", *sys.argv[1:]])
    sys.exit(ns.func(ns))
