"""cmd/jog: clamped, dead-man limited, refused while a goal or an e-stop holds, and filtered for obstacles."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from robotd import robotctl
from robotd.planning.controller import Controller
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import ControllerParams
from robotd.planning.types import Observation
from robotd.service.commands import validate_command
from robotd.service.jog import MAX_HOLD_S, Jog, JogLimits

from .conftest import free_port, wait_until
from .daemon_support import CORRIDOR, RunningDaemon, scenario_file, sim_config


def test_a_jog_is_clamped_and_never_holds_past_the_dead_man_timeout() -> None:
    jog = Jog(JogLimits(v_max=0.25, omega_max=0.8))
    d = jog.accept(5.0, -9.0, 60.0, now=100.0)
    assert d.accepted and "clamped" in d.reason
    assert jog.request is not None
    assert (jog.request.v, jog.request.omega) == (0.25, -0.8)
    assert jog.request.until == pytest.approx(100.0 + MAX_HOLD_S)
    assert jog.active(100.0 + MAX_HOLD_S - 1e-6) and not jog.active(100.0 + MAX_HOLD_S)
    assert not jog.accept(math.nan, 0.0, 0.3, now=0.0).accepted
    assert not jog.accept(0.1, 0.0, 0.3, now=0.0, busy="e-stop").accepted and jog.request is None


def test_keyboard_steps() -> None:
    step = robotctl._keyboard_twist
    assert step("w", 0.0, 0.0, 0.05, 0.1) == (0.05, 0.0)
    assert step("s", 0.05, 0.0, 0.05, 0.1) == (0.0, 0.0)
    assert step("a", 0.1, 0.0, 0.05, 0.1) == (0.1, 0.1)
    assert step("d", 0.1, 0.1, 0.05, 0.1) == (0.1, 0.0)
    assert step(" ", 0.2, 0.3, 0.05, 0.1) == (0.0, 0.0)
    assert step("x", 0.2, 0.3, 0.05, 0.1) == (0.2, 0.3)
    assert step("q", 0.2, 0.3, 0.05, 0.1) is None


def test_the_command_is_validated_like_every_other() -> None:
    from robotd.service.commands import GoalPolicy, Workspace

    policy = GoalPolicy(workspace=Workspace(x_min=0, x_max=10, y_min=0, y_max=10))
    ok = validate_command("jog", b'{"v": 0.1, "omega": 0.2, "hold": 0.3}', policy)
    assert getattr(ok, "jog", None) == (0.1, 0.2, 0.3)
    for bad in (b'{"v": "0.1"}', b'{"v": 0.1, "hold": 0}', b'{"omega": 1}', b'{"v": 1e999}', b"[]", b'{"v": 0.1, "x": 1}'):
        decision = validate_command("jog", bad, policy)
        assert getattr(decision, "accepted", True) is False, bad


def test_a_jog_towards_an_obstacle_is_slowed_by_the_safety_filter() -> None:
    params = ControllerParams()
    controller = Controller(params)
    pose = np.array([0.0, 0.0, 0.0])
    free = ObstacleSet.circles(np.zeros((0, 2)), np.zeros(0))
    wall = ObstacleSet.circles([[0.9, 0.0]], [0.3])

    def jogged(obstacles: ObstacleSet) -> np.ndarray:
        jog = Jog()
        jog.accept(0.25, 0.0, 0.3, now=0.0)
        controller.u_prev = np.array([0.25, 0.25])
        cmd = controller.step(Observation(0.0, pose, np.array([0.25, 0.25]), obstacles, None))
        return jog.apply(0.1, pose, obstacles, cmd, controller).wheel_speeds

    assert jogged(free) == pytest.approx([0.25, 0.25], abs=1e-3)
    near_wall = jogged(wall)
    assert float(np.mean(near_wall)) < 0.2  # the QP keeps the pseudo distance positive: slower


@pytest.mark.slow
def test_robotctl_jog_drives_the_real_daemon_and_the_dead_man_stops_it(tmp_path: Path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    connect = ["--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "testbot"]
    with RunningDaemon(cfg) as rd:
        from .daemon_support import Observer

        obs = Observer(port, "testbot")
        try:
            refused = obs.command("jog", {"v": 0.2})
            assert refused is not None and refused.status == "rejected" and "goal" in refused.reason
            assert obs.command("stop") is not None
            assert wait_until(lambda: (s := obs.latest("state")) is not None and abs(s["velocity"]["v"]) < 0.02, 20)
            x0 = obs.latest("state")["pose"]["x"]  # type: ignore[index]
            assert robotctl.main(["jog", "--v", "0.2", "--for", "2", *connect]) == 0
            moved = obs.latest("state")["pose"]["x"] - x0  # type: ignore[index]
            assert moved > 0.1, moved
            # one jog, then silence: the wheels are commanded to zero within the hold plus braking
            reply = obs.command("jog", {"v": 0.2, "hold": 0.5})
            assert reply is not None and reply.status == "accepted"
            sent = time.time_ns()
            assert wait_until(lambda: any(s["stamp_ns"] > sent and s["wheel_command"]["left"] > 0.01
                                          for s in obs.of("state")), 5)
            assert wait_until(lambda: any(s["stamp_ns"] > sent + 5e8 and abs(s["wheel_command"]["left"]) < 1e-6
                                          for s in obs.of("state")), 5)
            zero = next(s for s in obs.of("state") if s["stamp_ns"] > sent + 5e8 and abs(s["wheel_command"]["left"]) < 1e-6)
            print(f"dead man: wheels commanded to zero {(zero['stamp_ns'] - sent) / 1e9:.2f} s after the last jog"
                  " (hold 0.5 s, then braking)")
            assert obs.command("estop") is not None
            refused = obs.command("jog", {"v": 0.2})
            assert refused is not None and refused.status == "rejected" and "e-stop" in refused.reason
        finally:
            obs.close()
        assert rd.daemon is not None and rd.daemon.jog.count >= 15
