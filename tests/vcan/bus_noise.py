"""A third party on the robot's CAN bus, for the vcan suite's noise scenario.

    python -m tests.vcan.bus_noise CHANNEL [--other-rate HZ] [--malformed-rate HZ] [--our-nodes 0,1]

Sends, on an absolute schedule, until its standard input closes:

- at --other-rate: well-formed CAN Simple traffic of other nodes (ids 2..9 that are not ours):
  heartbeats and encoder estimates as other ODrives would send them, and Set_Input_Vel commands
  to them as another host would;
- at --malformed-rate: frames carrying OUR node ids that are not valid device messages, cycling
  through: a heartbeat 3 bytes long, an encoder estimate 4 bytes long, an encoder estimate with a
  NaN position, a frame with a command id CAN Simple does not have (0x1F). None of them is a
  valid command to an axis, so the twin ignores them too (it counts them as malformed).

Prints "ready" once its bus is open, and at the end one JSON line with what it sent:
{"other": n, "malformed": n, "malformed_by_kind": {...}, "send_errors": n, "seconds": s}.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import threading
import time
from collections import Counter

import can

SEND_TIMEOUT = 0.2  # [s] socketcan treats None as 0: always pass one
UNKNOWN_CMD = 0x1F


def other_frames(nodes: list[int], i: int) -> can.Message:
    """The i-th well-formed frame of another node (or to it)."""
    node = nodes[i % len(nodes)]
    kind = (i // len(nodes)) % 3
    if kind == 0:  # heartbeat: no error, CLOSED_LOOP_CONTROL, flags
        return can.Message(arbitration_id=node << 5 | 0x01, data=struct.pack("<IBBBB", 0, 8, 0, 0, 0), is_extended_id=False)
    if kind == 1:  # encoder estimates
        return can.Message(arbitration_id=node << 5 | 0x09, data=struct.pack("<ff", 0.01 * i, 1.5), is_extended_id=False)
    return can.Message(arbitration_id=node << 5 | 0x0D, data=struct.pack("<ff", 1.0, 0.0), is_extended_id=False)


MALFORMED_KINDS = ("heartbeat_3_bytes", "encoder_4_bytes", "encoder_nan", "unknown_command")


def malformed_frame(nodes: list[int], i: int) -> tuple[str, can.Message]:
    """The i-th malformed frame for one of our nodes, and its kind."""
    node = nodes[i % len(nodes)]
    kind = MALFORMED_KINDS[(i // len(nodes)) % len(MALFORMED_KINDS)]
    if kind == "heartbeat_3_bytes":
        data = b"\x00\x00\x00"
        cmd = 0x01
    elif kind == "encoder_4_bytes":
        data = struct.pack("<f", 1.0)
        cmd = 0x09
    elif kind == "encoder_nan":
        data = struct.pack("<ff", math.nan, 0.0)
        cmd = 0x09
    else:
        data = b"\x01\x02"
        cmd = UNKNOWN_CMD
    return kind, can.Message(arbitration_id=node << 5 | cmd, data=data, is_extended_id=False)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.vcan.bus_noise")
    p.add_argument("channel")
    p.add_argument("--other-rate", type=float, default=300.0, help="frames/s of other nodes")
    p.add_argument("--malformed-rate", type=float, default=50.0, help="malformed frames/s for our nodes")
    p.add_argument("--our-nodes", default="0,1", help="our node ids, comma-separated")
    args = p.parse_args(argv)
    ours = [int(n) for n in args.our_nodes.split(",")]
    others = [n for n in range(2, 10) if n not in ours]

    stop = threading.Event()
    def wait_for_stdin_to_close() -> None:
        sys.stdin.read()
        stop.set()

    threading.Thread(target=wait_for_stdin_to_close, daemon=True).start()

    sent: Counter[str] = Counter()
    bus = can.Bus(interface="socketcan", channel=args.channel)
    try:
        print("ready", flush=True)
        start = time.monotonic()
        next_other = next_bad = start
        i_other = i_bad = 0
        while not stop.is_set():
            now = time.monotonic()
            try:
                if args.other_rate > 0 and now >= next_other:
                    bus.send(other_frames(others, i_other), timeout=SEND_TIMEOUT)
                    i_other += 1
                    sent["other"] += 1
                    next_other += 1.0 / args.other_rate
                if args.malformed_rate > 0 and now >= next_bad:
                    kind, frame = malformed_frame(ours, i_bad)
                    bus.send(frame, timeout=SEND_TIMEOUT)
                    i_bad += 1
                    sent["malformed"] += 1
                    sent[f"malformed.{kind}"] += 1
                    next_bad += 1.0 / args.malformed_rate
            except can.CanError:
                sent["send_errors"] += 1
            due = min(next_other if args.other_rate > 0 else math.inf, next_bad if args.malformed_rate > 0 else math.inf)
            stop.wait(max(0.0, min(due - time.monotonic(), 0.05)))
        seconds = time.monotonic() - start
    finally:
        bus.shutdown()
    print(json.dumps({
        "other": sent["other"],
        "malformed": sent["malformed"],
        "malformed_by_kind": {k: sent[f"malformed.{k}"] for k in MALFORMED_KINDS},
        "send_errors": sent["send_errors"],
        "seconds": round(seconds, 3),
    }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
