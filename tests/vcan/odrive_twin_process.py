"""The ODrive twin as a process of its own on a SocketCAN interface, for the vcan suite.

    python -m tests.vcan.odrive_twin_process CHANNEL TWIN_CONFIG_JSON

Prints "ready" once it is on the bus; for each line "snapshot" on its standard input it prints
the twin's snapshot as one JSON line; when its standard input closes it stops and exits 0. Unknown
requests are answered with a JSON error line. The plant is a first-order motor (time constant 20 ms).
"""

from __future__ import annotations

import json
import sys

import can

from firmware_sim.odrive import FirstOrderPlant, OdriveTwin, OdriveTwinConfig

PLANT_TIME_CONSTANT = 0.02  # [s]


def main(argv: list[str]) -> int:
    channel, config_json = argv
    config = OdriveTwinConfig.model_validate_json(config_json)
    bus = can.Bus(interface="socketcan", channel=channel)
    twin = OdriveTwin(bus, FirstOrderPlant(time_constant=PLANT_TIME_CONSTANT), config)
    try:
        with twin:
            print("ready", flush=True)
            for request in sys.stdin:  # until the test closes our stdin
                if request.strip() == "snapshot":
                    print(json.dumps(twin.snapshot()), flush=True)
                else:
                    print(json.dumps({"error": f"unknown request {request.strip()!r}"}), flush=True)
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
