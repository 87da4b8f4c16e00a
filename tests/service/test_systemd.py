"""systemd units: `systemd-analyze verify` clean, security exposure <= 1.7, networkd, sysusers and udev files.

`systemd-analyze verify` checks that ExecStart= exists, so the units are verified inside a
temporary root (--root) holding the distribution's unit files, the units themselves, and
executable stand-ins at the install path /opt/robotd/bin/ - the units are checked as shipped.
CI needs the Debian package `systemd` (systemd-analyze, systemd-sysusers).
"""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
from pathlib import Path

import pytest

SYSTEMD_DIR = Path(__file__).resolve().parents[2] / "systemd"
UNITS = ("robotd.service", "firmware-sim.service")
SYSTEM_UNITS = Path("/usr/lib/systemd/system")
EXPOSURE_TARGET = 1.7
UDEV_DIR = SYSTEMD_DIR.parent / "udev"
CAN_DEVICE = "sys-subsystem-net-devices-can0.device"

analyze = shutil.which("systemd-analyze")
needs_analyze = pytest.mark.skipif(
    analyze is None or not SYSTEM_UNITS.is_dir(),
    reason="systemd-analyze or /usr/lib/systemd/system missing (install the Debian package 'systemd')",
)


def _unit(name: str) -> dict[str, list[tuple[str, str]]]:
    """Sections of a unit file as ordered (key, value) lists (keys may repeat)."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    for line in (SYSTEMD_DIR / name).read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), [])
            continue
        key, _, value = line.partition("=")
        assert current is not None, f"{name}: {line!r} outside a section"
        current.append((key, value))
    return sections


def _values(name: str, section: str, key: str) -> list[str]:
    return [v for k, v in _unit(name)[section] if k == key]


@pytest.fixture(scope="module")
def fake_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("root")
    shutil.copytree(SYSTEM_UNITS, root / "usr/lib/systemd/system", symlinks=True)
    (root / "etc/systemd/system").mkdir(parents=True)
    bindir = root / "opt/robotd/bin"
    bindir.mkdir(parents=True)
    for exe in ("robotd", "firmware-sim"):
        (bindir / exe).write_text("#!/bin/sh\nexit 0\n")
        (bindir / exe).chmod(0o755)
    return root


def _verify(root: Path, *units: str) -> subprocess.CompletedProcess[str]:
    assert analyze is not None
    return subprocess.run(
        [analyze, "verify", f"--root={root}", "--man=no", *units], capture_output=True, text=True, timeout=60
    )


@needs_analyze
def test_units_verify_without_warnings(fake_root: Path) -> None:
    for unit in UNITS:
        shutil.copy(SYSTEMD_DIR / unit, fake_root / "etc/systemd/system" / unit)
    result = _verify(fake_root, *UNITS)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and result.stderr == "", result.stdout + result.stderr


@needs_analyze
def test_verify_does_report_a_broken_unit(fake_root: Path) -> None:
    """The check above can fail: verify in this root prints what is wrong with a bad unit."""
    bad = fake_root / "etc/systemd/system/broken-robotd.service"
    bad.write_text("[Service]\nExecStart=/opt/robotd/bin/nonexistent\nProtectSystem=bogus\nTypo=1\n")
    result = _verify(fake_root, "broken-robotd.service")
    output = result.stdout + result.stderr
    assert "Unknown key 'Typo'" in output
    assert "protect system" in output.lower()
    assert "nonexistent" in output


def _exposure(unit: Path) -> float:
    assert analyze is not None
    result = subprocess.run(
        [analyze, "security", "--offline=yes", "--no-pager", str(unit)], capture_output=True, text=True, timeout=60
    )
    match = re.search(r"Overall exposure level for \S+: (\d+(?:\.\d+)?)", result.stdout)
    assert match, result.stdout + result.stderr
    return float(match.group(1))


@needs_analyze
@pytest.mark.parametrize("unit", UNITS)
def test_security_exposure_is_at_most_the_target(unit: str) -> None:
    exposure = _exposure(SYSTEMD_DIR / unit)
    print(f"{unit}: exposure {exposure}")
    assert exposure <= EXPOSURE_TARGET


@needs_analyze
def test_exposure_measure_can_fail(tmp_path: Path) -> None:
    plain = tmp_path / "plain.service"
    plain.write_text("[Service]\nExecStart=/bin/true\n")
    assert _exposure(plain) > EXPOSURE_TARGET


def test_robotd_service_has_what_the_daemon_needs() -> None:
    service = dict(_unit("robotd.service")["Service"])
    assert service["Type"] == "notify"
    assert service["ExecStart"] == "/opt/robotd/bin/robotd --config /etc/robotd/config.toml $ROBOTD_ARGS"
    assert service["ExecStartPre"] == "/opt/robotd/bin/robotd --check-config /etc/robotd/config.toml"
    assert service["EnvironmentFile"] == "-/etc/robotd/robotd.env"
    assert service["StateDirectory"] == "robotd"  # $STATE_DIRECTORY: e-stop latch, recordings
    assert "2" in service["RestartPreventExitStatus"].split()
    assert service["WatchdogSec"] and service["Restart"] == "on-failure"
    assert service["User"] == "robotd"
    assert set(service["SupplementaryGroups"].split()) == {"dialout", "video"}
    families = set(service["RestrictAddressFamilies"].split())
    assert {"AF_CAN", "AF_NETLINK", "AF_INET", "AF_INET6", "AF_UNIX"} == families
    for key in ("ProtectSystem", "NoNewPrivileges", "PrivateTmp", "ProtectHome", "MemoryDenyWriteExecute"):
        assert service[key] in ("strict", "yes"), key
    assert service["DevicePolicy"] == "closed"
    allowed = _values("robotd.service", "Service", "DeviceAllow")
    assert {"char-ttyUSB rw", "char-ttyACM rw", "char-video4linux rw"} <= set(allowed)
    assert service["CapabilityBoundingSet"] == ""


def test_networkd_files() -> None:
    def read(name: str) -> configparser.ConfigParser:
        cp = configparser.ConfigParser(strict=True, interpolation=None)
        cp.optionxform = str  # type: ignore[assignment,method-assign]
        cp.read_string((SYSTEMD_DIR / name).read_text())
        return cp

    netdev = read("80-vcan.netdev")
    assert dict(netdev["NetDev"]) == {"Name": "vcan0", "Kind": "vcan"}
    vcan = read("80-vcan.network")
    assert vcan["Match"]["Name"] == "vcan0"
    can0 = read("80-can0.network")
    assert can0["Match"]["Name"] == "can0"
    assert can0["CAN"]["BitRate"] == "250000"


@pytest.mark.skipif(shutil.which("systemd-sysusers") is None, reason="systemd-sysusers missing (package systemd)")
def test_sysusers_creates_the_robotd_user(tmp_path: Path) -> None:
    etc = tmp_path / "etc"
    etc.mkdir()
    (etc / "passwd").write_text("root:x:0:0:root:/root:/bin/sh\n")
    (etc / "group").write_text("root:x:0:\ndialout:x:20:\nvideo:x:44:\n")
    result = subprocess.run(
        ["systemd-sysusers", f"--root={tmp_path}", str(SYSTEMD_DIR / "sysusers.d/robotd.conf")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert re.search(r"^robotd:x:\d+:\d+:", (etc / "passwd").read_text(), re.M)
    groups = {line.split(":")[0]: line.split(":")[3] for line in (etc / "group").read_text().splitlines()}
    assert "robotd" in groups["dialout"].split(",") and "robotd" in groups["video"].split(",")


def test_robotd_service_is_bound_to_the_can_device() -> None:
    unit = _unit("robotd.service")["Unit"]
    assert ("BindsTo", CAN_DEVICE) in unit
    after = " ".join(v for k, v in unit if k == "After").split()
    assert CAN_DEVICE in after and "network-online.target" in after
    can0 = (SYSTEMD_DIR / "80-can0.network").read_text()
    assert "RequiredForOnline=carrier" in can0


def bench_rig_unit() -> str:
    """robotd.service as docs/deploy.md installs it on a bench rig: without the two can0.device lines."""
    text = (SYSTEMD_DIR / "robotd.service").read_text()
    return "".join(line for line in text.splitlines(keepends=True) if "can0.device" not in line)


@needs_analyze
def test_bench_rig_variant_verifies(fake_root: Path) -> None:
    text = bench_rig_unit()
    assert CAN_DEVICE not in text and "ExecStartPre=" in text
    (fake_root / "etc/systemd/system/robotd.service").write_text(text)
    result = _verify(fake_root, "robotd.service")
    assert result.returncode == 0 and result.stdout + result.stderr == "", result.stdout + result.stderr


def _udev_rules() -> list[str]:
    lines = []
    for line in (UDEV_DIR / "70-robotd.rules").read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            lines.append(line)
    return lines


_UDEV_TERM = re.compile(r'^\s*([A-Z]+(?:\{[A-Za-z_]+\})?)\s*(==|!=|\+=|=|:=)\s*"([^"]*)"\s*$')


def test_udev_rules_are_well_formed() -> None:
    """Each rule: comma-separated KEY op "value" terms, matches before assignments, names under /dev/robotd/."""
    symlinks = []
    for line in _udev_rules():
        terms = [_UDEV_TERM.match(t if t.endswith('"') else t + '"') for t in line.split('", ')]
        assert all(terms), line
        ops = [m.group(2) for m in terms if m]
        keys = [m.group(1) for m in terms if m]
        first_assignment = next(i for i, op in enumerate(ops) if op not in ("==", "!="))
        assert all(op in ("==", "!=") for op in ops[:first_assignment]), line
        assert all(op not in ("==", "!=") for op in ops[first_assignment:]), line
        assert keys[0] == "SUBSYSTEM", line
        symlinks += [m.group(3) for m in terms if m and m.group(1) == "SYMLINK"]
    assert symlinks and all(s.startswith("robotd/") for s in symlinks)
    # the four sensors of the default robot description, and the camera
    assert {"robotd/us_front_left", "robotd/us_front_right", "robotd/us_left", "robotd/us_right", "robotd/camera"} \
        <= set(symlinks)


def test_udev_rules_for_ch340_match_the_usb_port() -> None:
    """A CH340 has no serial number: its rules must match the port (KERNELS==), never ATTRS{serial}."""
    ch340 = [line for line in _udev_rules() if '"1a86"' in line]
    assert len(ch340) == 4
    assert all('KERNELS=="' in line and "ATTRS{serial}" not in line for line in ch340)
    assert len({re.search(r'KERNELS=="([^"]+)"', line).group(1) for line in ch340}) == 4  # type: ignore[union-attr]


def test_can_link_file_names_can0() -> None:
    cp = configparser.ConfigParser(strict=True, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read_string((UDEV_DIR / "80-robotd-can.link").read_text())
    assert cp["Link"]["Name"] == "can0"
    assert cp["Match"]["Driver"]


def test_example_robot_config_uses_the_udev_names() -> None:
    text = (SYSTEMD_DIR.parent / "examples" / "robot.toml").read_text()
    for name in ("us_front_left", "us_front_right", "us_left", "us_right", "camera"):
        assert f'"/dev/robotd/{name}"' in text, name


def test_the_control_loop_runs_real_time_below_the_twin_and_its_children_do_not() -> None:
    """robotd's main thread (the control loop) SCHED_FIFO, what it creates (zenoh threads, the
    planner worker) normal again (reset on fork); the bench twin above it (docs/service.md)."""
    robotd = dict(_unit("robotd.service")["Service"])
    twin = dict(_unit("firmware-sim.service")["Service"])
    assert robotd["CPUSchedulingPolicy"] == "fifo" and robotd["CPUSchedulingResetOnFork"] == "yes"
    assert twin["CPUSchedulingPolicy"] == "fifo"
    assert 1 <= int(robotd["CPUSchedulingPriority"]) < int(twin["CPUSchedulingPriority"]) < 50  # below irq threads
