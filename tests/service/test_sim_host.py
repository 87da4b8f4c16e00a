"""The service reaches the twin only through robotd/service/sim_host.py, lazily, with typed values."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from robotd.service.config import parse_config
from robotd.service.sim_host import ScenarioInfo, SimHost, TruthVerdict, check_fault, load_scenario
from tests.service.daemon_support import CORRIDOR, scenario_file

SERVICE = Path(__file__).resolve().parents[2] / "robotd" / "service"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_only_the_sim_host_imports_the_twin() -> None:
    offenders = {p.name: sorted(m for m in _imports(p) if m.split(".")[0] == "firmware_sim")
                 for p in SERVICE.glob("*.py") if p.name != "sim_host.py"}
    assert not {k: v for k, v in offenders.items() if v}, offenders


def test_the_service_and_its_config_load_without_the_twin() -> None:
    code = ("import sys, robotd.service.config, robotd.service.daemon, robotd.service.main; "
            "from robotd.service.config import parse_config; "
            "parse_config({'workspace': {'x_min': 0, 'x_max': 5, 'y_min': 0, 'y_max': 5}}); "
            "print(sorted(m for m in sys.modules if m.startswith('firmware_sim')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", out


def test_scenarios_and_fault_specs_through_the_host(tmp_path: Path) -> None:
    info = load_scenario(scenario_file(tmp_path, CORRIDOR))
    assert info == ScenarioInfo("test_corridor", 24.0, 6.0, (1.5, 3.0, 0.0), (22.0, 3.0), None, 0.3, 120.0)
    check_fault("can_loss=0.3")
    with pytest.raises(ValueError, match="can_loss"):
        check_fault("can_loss=3")
    with pytest.raises(ValueError):
        load_scenario(str(tmp_path / "missing.toml"))


def test_start_truth_stop(tmp_path: Path) -> None:
    cfg = parse_config({"sim": {"enabled": True, "scenario": scenario_file(tmp_path, CORRIDOR)},
                        "camera": {"enabled": False}}, "test")
    host = SimHost(cfg, can_channel=f"sim-host-test-{id(tmp_path):x}")
    drivers = host.start()
    try:
        assert drivers.motors.interface == "virtual" and drivers.camera is None
        truth = host.truth()
        assert isinstance(truth, TruthVerdict) and not truth.collided
        assert truth.pose[:2] == pytest.approx((1.5, 3.0), abs=1e-6)
        assert set(host.axis_states().values()) <= {"IDLE", "UNDEFINED", "STARTUP_SEQUENCE"}
    finally:
        host.stop()
        host.stop()  # idempotent
