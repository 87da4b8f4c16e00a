"""MemoryDenyWriteExecute=yes in robotd.service: the daemon's libraries work without W+X memory.

systemd enforces MemoryDenyWriteExecute with a seccomp filter (no mapping both writable and
executable, no making memory executable later). The kernel's PR_SET_MDWE
(PR_MDWE_REFUSE_EXEC_GAIN, Linux >= 6.3) enforces the same rule per process, so a child process
sets it and then imports and exercises the libraries the daemon uses.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent(
    """
    import ctypes, mmap, sys
    libc = ctypes.CDLL(None, use_errno=True)
    PR_SET_MDWE, PR_MDWE_REFUSE_EXEC_GAIN = 65, 1
    if libc.prctl(PR_SET_MDWE, PR_MDWE_REFUSE_EXEC_GAIN, 0, 0, 0) != 0:
        print("UNSUPPORTED"); sys.exit(0)
    try:
        mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
        print("NOT ENFORCED"); sys.exit(1)
    except OSError:
        pass
    import json
    import numpy as np, scipy.optimize, scipy.sparse, scipy.spatial, osqp, cv2, zenoh, can, serial
    import shapely.geometry, pydantic, mcap, tqdm
    import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
    import robotd.planning.obstacles, robotd.planning.kinematics
    import robotd.service.zenoh_link, robotd.service.recorder, robotd.service.sdnotify, robotd.robotctl
    rng = np.random.default_rng(0)
    a = rng.random((200, 200)); np.linalg.inv(a); np.linalg.svd(a)
    scipy.spatial.cKDTree(rng.random((100, 2))).query([0.5, 0.5])
    s = osqp.OSQP()
    s.setup(scipy.sparse.csc_matrix(np.eye(2)), np.ones(2), scipy.sparse.csc_matrix(np.eye(2)),
            -np.ones(2), np.ones(2), verbose=False)
    assert s.solve().info.status == "solved"
    ok, jpg = cv2.imencode(".jpg", np.zeros((120, 160, 3), np.uint8)); assert ok
    assert cv2.imdecode(jpg, cv2.IMREAD_COLOR).shape == (120, 160, 3)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"'); conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    z = zenoh.open(conf); z.put("robot/mdwe/state", b"{}"); z.close()
    bus = can.Bus(interface="virtual", channel="mdwe"); bus.send(can.Message(arbitration_id=1)); bus.shutdown()
    fig, ax = plt.subplots(); ax.plot([0, 1]); fig.canvas.draw(); plt.close(fig)
    # the exports: foxglove-sdk (Rust) encoders and WebSocket server, rosbags' CDR
    from robotd.telemetry.foxglove_msgs import FoxgloveEncoder
    from robotd.telemetry.foxglove_live import FoxgloveBridge, start_server
    from robotd.telemetry.ros2_msgs import Ros2Encoder
    state = {"robot_id": "m", "stamp_ns": 1, "pose": {"x": 1.0, "y": 2.0, "yaw": 0.3}, "velocity": {"v": 0.1, "omega": 0.0}}
    assert all(m.encode() for m in FoxgloveEncoder().encode("state", state))
    bridge = FoxgloveBridge("m"); server = start_server(bridge, port=0); bridge.handle("state", state); server.stop()
    assert all(m.cdr for m in Ros2Encoder("m").encode("state", state))
    print("OK")
    """
)


def test_the_stack_runs_with_memory_deny_write_execute() -> None:
    result = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=120)
    if result.stdout.strip() == "UNSUPPORTED":
        pytest.skip("kernel without PR_SET_MDWE (Linux < 6.3)")
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip().endswith("OK"), result.stdout + result.stderr
