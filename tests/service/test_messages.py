"""Telemetry and command models: schema fields, JSON round trip, finite numbers, conversions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from robotd.planning.obstacles import ObstacleSet
from robotd.planning.types import Diagnostics
from robotd.service import messages as m

from . import samples


def test_every_topic_has_a_sample_and_the_header_fields() -> None:
    msgs = samples.all_topics()
    assert set(msgs) == set(m.TELEMETRY)
    for topic, model in m.TELEMETRY.items():
        props = m.json_schema(model)["properties"]
        assert {"schema_version", "robot_id", "stamp_ns"} <= set(props), topic
        assert isinstance(msgs[topic], model)


@pytest.mark.parametrize("topic", list(m.TELEMETRY))
def test_json_round_trip(topic: str) -> None:
    msg = samples.all_topics()[topic]
    text = msg.model_dump_json()
    assert json.loads(text)["schema_version"] == m.SCHEMA_VERSION
    assert m.TELEMETRY[topic].model_validate_json(text) == msg


@pytest.mark.parametrize("model", [*m.TELEMETRY.values(), *m.COMMANDS.values(), m.CommandReply])
def test_schemas_forbid_unknown_fields(model: type) -> None:
    assert m.json_schema(model)["additionalProperties"] is False


def test_non_finite_numbers_are_rejected() -> None:
    good = samples.state().model_dump()
    for bad in (math.nan, math.inf, -math.inf):
        broken = {**good, "pose": {**good["pose"], "x": bad}}
        with pytest.raises(ValidationError, match="finite"):
            m.StateMsg.model_validate(broken)


def test_wrong_schema_version_and_robot_id_are_rejected() -> None:
    good = samples.state().model_dump()
    with pytest.raises(ValidationError, match="schema_version"):
        m.StateMsg.model_validate({**good, "schema_version": 2})
    with pytest.raises(ValidationError, match="robot_id"):
        m.StateMsg.model_validate({**good, "robot_id": "a/b"})
    with pytest.raises(ValidationError, match="robot_id"):
        m.StateMsg.model_validate({**good, "robot_id": "*"})


def test_keys() -> None:
    assert m.telemetry_key("r1", "sensors/ultrasonic") == "robot/r1/sensors/ultrasonic"
    assert m.command_key("r1", "goal") == "robot/r1/cmd/goal"
    assert m.valid_robot_id("robot-7_b") and not m.valid_robot_id("r 1") and not m.valid_robot_id("")


def test_obstacles_from_obstacle_set_keeps_geometry_and_drops_non_finite_rows() -> None:
    obs = ObstacleSet.concat(
        [
            ObstacleSet.circles([[1.0, 2.0]], [0.5], velocity=[[0.2, -0.1]]),
            ObstacleSet.superquadrics([[4.0, 5.0]], [[1.0, 0.4]], [[2.0, 3.0]], yaw=0.7),
            ObstacleSet.circles([[np.nan, 0.0]], [0.5]),
        ]
    )
    msg = m.ObstaclesMsg.from_obstacle_set("r1", 5, obs)
    assert [o.model_dump() for o in msg.obstacles] == [
        {"x": 1.0, "y": 2.0, "h1": 0.5, "h2": 0.5, "m": 1.0, "n": 1.0, "yaw": 0.0, "vx": 0.2, "vy": -0.1},
        {"x": 4.0, "y": 5.0, "h1": 1.0, "h2": 0.4, "m": 2.0, "n": 3.0, "yaw": 0.7, "vx": 0.0, "vy": 0.0},
    ]
    assert m.ObstaclesMsg.from_obstacle_set("r1", 5, ObstacleSet.empty()).obstacles == []


def test_plan_from_diagnostics_maps_infinity_to_null() -> None:
    d = Diagnostics(
        global_path=np.array([[0.0, 0.0], [1.0, np.inf], [2.0, 2.0]]),
        local_trajectory=np.array([[0.0, 0.0, 0.1], [0.1, 0.0, 0.1]]),
        qp_status="solved",
        replanned=True,
        replan_ms=35.5,
    )
    assert d.min_pseudo_distance == math.inf
    msg = m.PlanMsg.from_diagnostics("r1", 7, d)
    assert msg.global_path == [(0.0, 0.0), (2.0, 2.0)]
    assert msg.local_trajectory == [(0.0, 0.0, 0.1), (0.1, 0.0, 0.1)]
    assert msg.min_pseudo_distance is None
    assert msg.replan_ms == 35.5 and msg.replanned and msg.qp_status == "solved"
    assert m.PlanMsg.from_diagnostics("r1", 7, Diagnostics()).replan_ms is None
