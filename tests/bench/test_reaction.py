"""robotd-bench reaction: the disc that appears ahead, against the same drive without it."""

from __future__ import annotations

import pytest

from robotd.bench import reaction


@pytest.mark.parametrize("perception", ["ideal", "sensors"])
def test_the_response_is_measured_against_the_drive_without_the_disc(perception: str) -> None:
    rec = reaction.run_case(1.0, "inline", 3, perception=perception)
    assert rec["perception"] == perception
    assert rec["control_matched"], "the control drive must command the same until the disc appears"
    assert rec["first_response_steps"] is not None and rec["first_response_steps"] >= 1
    assert rec["contact"] is False and rec["min_clearance_m"] > 0.0


def test_a_disc_beyond_every_sensor_draws_no_response_in_sensors_mode() -> None:
    # 8 m ahead: outside the sonar (4 m) and the camera's floor view; the commands stay the
    # control run's for the 60 steps measured (ideal perception sees it and changes the plan)
    assert reaction.run_case(8.0, "inline", 3, perception="sensors")["first_response_steps"] is None
    assert reaction.run_case(8.0, "inline", 3, perception="ideal")["first_response_steps"] is not None
