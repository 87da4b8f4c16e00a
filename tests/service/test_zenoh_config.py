"""The [zenoh] configuration section: defaults, validation errors that name the key, built configs."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from pydantic import ValidationError

from robotd.service.zenoh_config import (
    ZenohAcl,
    ZenohAuth,
    ZenohConfig,
    ZenohConfigError,
    access_control,
    client_config,
    read_dictionary_users,
    session_config,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "zenoh"


def test_defaults_are_a_local_peer_without_commands() -> None:
    cfg = ZenohConfig()
    assert cfg.mode == "peer"
    assert cfg.listen == ["tcp/127.0.0.1:7447"]
    assert not cfg.commands_enabled and not cfg.multicast_scouting
    conf = session_config(cfg)
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("access_control/enabled")) is False
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 10000  # zenoh's own default


def test_the_lease_reaches_zenoh_in_milliseconds() -> None:
    conf = session_config(ZenohConfig(lease=23.5))
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 23500


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "client"}, "zenoh.routers: client mode needs at least one router"),
        ({"mode": "router"}, "mode"),
        ({"listen": ["127.0.0.1:7447"]}, "zenoh.listen: '127.0.0.1:7447' is not a zenoh endpoint"),
        ({"routers": ["tcp:/x"]}, "zenoh.routers"),
        ({"listen": []}, "zenoh.listen: peer mode needs"),
        ({"robot_id": "a/b"}, "robot_id"),
        ({"command_timeout": 0}, "command_timeout"),
        ({"acl": {"operators": ["op"]}}, "zenoh.acl needs zenoh.auth.dictionary_file"),
        ({"typo": 1}, "typo"),
        (
            {"mode": "client", "routers": ["tcp/127.0.0.1:7447"], "auth": {"dictionary_file": "c.txt"}, "acl": {}},
            "put the access control on the router",
        ),
    ],
)
def test_bad_sections_name_the_key(kwargs: dict, message: str) -> None:
    with pytest.raises(ValidationError) as err:
        ZenohConfig(**kwargs)
    assert message in str(err.value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"user": "robot1"}, "user and password_file go together"),
        ({}, "give dictionary_file"),
        ({"user": "a b", "password_file": "p"}, "zenoh.auth.user"),
    ],
)
def test_bad_auth_sections(kwargs: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        ZenohAuth(**kwargs)


def test_bad_operator_name() -> None:
    with pytest.raises(ValidationError, match=r"zenoh.acl.operators"):
        ZenohAcl(operators=["bad user"])


def test_client_mode_connects_to_the_routers(tmp_path: Path) -> None:
    pw = tmp_path / "pw"
    pw.write_text("s3cret\n")
    cfg = ZenohConfig(
        mode="client",
        routers=["tcp/10.0.0.1:7447"],
        auth=ZenohAuth(user="robot1", password_file=pw),
    )
    conf = session_config(cfg)
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/10.0.0.1:7447"]
    usrpwd = json.loads(conf.get_json("transport/auth/usrpwd"))
    assert usrpwd["user"] == "robot1" and usrpwd["password"] == "s3cret"


def test_auth_files_are_checked_when_the_session_config_is_built(tmp_path: Path) -> None:
    missing = ZenohConfig(auth=ZenohAuth(dictionary_file=tmp_path / "nope.txt"))
    with pytest.raises(ZenohConfigError, match=r"zenoh.auth.dictionary_file: cannot read"):
        session_config(missing)
    bad = tmp_path / "bad.txt"
    bad.write_text("alice:pw\nbob-without-password\n")
    with pytest.raises(ZenohConfigError, match="line 2 is not 'user:password'"):
        read_dictionary_users(bad)
    empty_pw = tmp_path / "empty"
    empty_pw.write_text("\n")
    with pytest.raises(ZenohConfigError, match=r"password_file: .* is empty"):
        session_config(ZenohConfig(auth=ZenohAuth(user="r", password_file=empty_pw)))


def test_acl_lets_everyone_read_and_operators_command() -> None:
    acl = access_control("r1", ["operator"])
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["commands-query"]["key_exprs"] == ["robot/r1/cmd/**"]
    assert rules["commands-query"]["flows"] == ["ingress"]
    policies = {tuple(p["subjects"]): p["rules"] for p in acl["policies"]}
    assert policies[("operators",)] == ["commands-query", "commands-reply"]
    assert not any("commands" in r for r in policies[("authenticated",)])
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["operators"]["usernames"] == ["operator"]
    # No operators: nobody can command.
    assert all("commands-query" not in p["rules"] for p in access_control("r1", [])["policies"])


def test_the_shipped_example_parses_and_builds() -> None:
    section = tomllib.loads((EXAMPLE / "robotd-zenoh.toml").read_text())["zenoh"]
    cfg = ZenohConfig.model_validate(section)
    assert cfg.commands_enabled and cfg.acl is not None and cfg.acl.operators == ["operator"]
    assert read_dictionary_users(EXAMPLE / "credentials.txt") == ["operator", "viewer"]
    local = cfg.model_copy(update={"auth": ZenohAuth(dictionary_file=EXAMPLE / "credentials.txt")})
    conf = session_config(local)
    assert json.loads(conf.get_json("access_control/default_permission")) == "deny"


def test_client_config_checks_its_arguments() -> None:
    with pytest.raises(ZenohConfigError):
        client_config([])
    with pytest.raises(ValueError, match="not a zenoh endpoint"):
        client_config(["localhost:7447"])
    with pytest.raises(ZenohConfigError, match="together"):
        client_config(["tcp/127.0.0.1:7447"], user="operator")
    conf = client_config(["tcp/127.0.0.1:7447"], user="operator", password="pw")
    assert json.loads(conf.get_json("mode")) == "client"
