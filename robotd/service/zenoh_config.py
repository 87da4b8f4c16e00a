"""The ``[zenoh]`` configuration section and the zenoh session configurations built from it.

The robot runs a zenoh *peer* by default, listening on ``listen`` (127.0.0.1:7447 unless
configured: nothing is reachable from the network until the configuration says so). In *client*
mode it joins the zenoh ``routers`` instead, which is how a fleet shares one telemetry network.
Multicast scouting is off unless enabled, so a robot only talks to the endpoints it is given.

Security (``auth`` and ``acl``): with ``auth.dictionary_file`` every connecting session must log
in with a user name and password from that file (zenoh ``transport/auth/usrpwd``); with ``acl`` the
robot's zenoh runtime enforces an access-control policy (default deny): every authenticated user
may read telemetry (subscribe, and query the latest values), only the ``acl.operators`` may send
commands (query ``robot/<id>/cmd/**``).
"""

from __future__ import annotations

import ipaddress
import json
import re
from pathlib import Path
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .messages import ROBOT_ID_PATTERN, TELEMETRY, telemetry_key

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"

_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s]+$")
_USER_RE = re.compile(r"^[A-Za-z0-9_.@\-]{1,64}$")


class ZenohConfigError(ValueError):
    """A zenoh configuration that cannot work; the message names the key."""


def _check_endpoints(key: str, endpoints: list[str]) -> list[str]:
    for e in endpoints:
        if not _ENDPOINT_RE.match(e):
            raise ValueError(
                f"{key}: {e!r} is not a zenoh endpoint; expected <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
            )
    return endpoints


class ZenohAuth(BaseModel):
    """User/password authentication (zenoh ``transport/auth/usrpwd``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dictionary_file: Path | None = Field(
        None, description="file of 'user:password' lines: who may connect to this robot"
    )
    user: str | None = Field(None, description="this robot's own user name, to log in to routers and peers")
    password_file: Path | None = Field(None, description="file whose first line is this robot's password")

    @model_validator(mode="after")
    def _check(self) -> ZenohAuth:
        if (self.user is None) != (self.password_file is None):
            raise ValueError("zenoh.auth: user and password_file go together (give both or neither)")
        if self.user is None and self.dictionary_file is None:
            raise ValueError("zenoh.auth: give dictionary_file (who may connect) and/or user + password_file")
        if self.user is not None and not _USER_RE.match(self.user):
            raise ValueError(f"zenoh.auth.user: {self.user!r} must be 1-64 of A-Z a-z 0-9 _ . @ -")
        return self


class ZenohAcl(BaseModel):
    """Access control: telemetry for every authenticated user, commands for the operators only."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    operators: list[str] = Field(default_factory=list, description="user names allowed to send commands")

    @field_validator("operators")
    @classmethod
    def _users(cls, v: list[str]) -> list[str]:
        for u in v:
            if not _USER_RE.match(u):
                raise ValueError(f"zenoh.acl.operators: {u!r} must be 1-64 of A-Z a-z 0-9 _ . @ -")
        return v


class ZenohConfig(BaseModel):
    """The ``[zenoh]`` section of robotd's configuration."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["peer", "client"] = Field("peer", description="peer: listen for operators; client: join routers")
    robot_id: str = Field("robot1", pattern=ROBOT_ID_PATTERN, description="the robot/<robot_id>/ key prefix")
    listen: list[str] = Field(
        default_factory=lambda: [DEFAULT_LISTEN], description="peer mode: endpoints to listen on"
    )
    connect: list[str] = Field(default_factory=list, description="peer mode: other peers or routers to connect to")
    routers: list[str] = Field(default_factory=list, description="zenoh routers to join (required in client mode)")
    multicast_scouting: bool = Field(False, description="discover peers by UDP multicast on the LAN")
    commands_enabled: bool = Field(False, description="serve cmd/goal, cmd/stop, cmd/resume, cmd/estop, cmd/jog")
    command_timeout: float = Field(
        1.0, gt=0, le=10, description="how long a command waits for the daemon's decision [s]"
    )
    lease: float = Field(
        10.0, ge=1, le=600, description="zenoh's link lease [s]: a peer silent this long loses its links (and what is"
        " published to it until they reconnect); set it above the longest stall the robot computer can survive",
    )
    auth: ZenohAuth | None = Field(None, description="user/password authentication; null: none")
    acl: ZenohAcl | None = Field(None, description="access control (needs auth.dictionary_file); null: none")
    router_acl: bool = Field(
        False, description="client mode: the routers enforce login and an ACL on robot/<id>/cmd/** (needed for"
        " commands in client mode outside the simulator)",
    )

    @field_validator("listen", "connect", "routers")
    @classmethod
    def _endpoints(cls, v: list[str], info: Any) -> list[str]:
        return _check_endpoints(f"zenoh.{info.field_name}", v)

    @model_validator(mode="after")
    def _check(self) -> ZenohConfig:
        if self.mode == "client" and not self.routers:
            raise ValueError("zenoh.routers: client mode needs at least one router endpoint")
        if self.mode == "peer" and not self.listen:
            raise ValueError("zenoh.listen: peer mode needs at least one endpoint to listen on")
        if self.acl is not None:
            if self.auth is None or self.auth.dictionary_file is None:
                raise ValueError(
                    "zenoh.acl needs zenoh.auth.dictionary_file: without authentication the"
                    " access control cannot tell users apart"
                )
            if self.mode == "client":
                raise ValueError(
                    "zenoh.acl: in client mode commands reach the robot through its router, which hides"
                    " the operator's user name; put the access control on the router instead"
                )
        return self


    def command_security(self, simulator: bool) -> tuple[bool, str]:
        """(allowed, why) for commands with this section: secured, or open only where that is safe.

        Commands need authentication and an ACL (operators) unless robotd runs the in-process
        simulator and listens on loopback addresses only, with no other peer or router."""
        if not self.commands_enabled:
            return True, "commands disabled"
        if self.mode == "peer":
            secured = self.auth is not None and self.auth.dictionary_file is not None and self.acl is not None \
                and bool(self.acl.operators)
            if secured:
                return True, "login and ACL"
            local = all(is_loopback(e) for e in self.listen) and not self.connect
            if simulator and local:
                return True, f"open: simulator on {', '.join(self.listen)} only"
            missing = "zenoh.auth.dictionary_file and zenoh.acl.operators"
            where = "the in-process simulator" if simulator else "a robot (sim off)"
            return False, (
                f"zenoh.commands_enabled = true needs {missing} (login and access control) on {where} listening on"
                f" {', '.join(self.listen)}{' connected to ' + ', '.join(self.connect) if self.connect else ''};"
                " only the in-process simulator on 127.0.0.1 may take commands without them"
                " (see examples/zenoh/robotd-zenoh.toml)"
            )
        secured = self.auth is not None and self.auth.user is not None and self.router_acl
        if secured:
            return True, "router login and router ACL"
        if simulator and all(is_loopback(e) for e in self.routers):
            return True, f"open: simulator with routers {', '.join(self.routers)} on loopback"
        return False, (
            "zenoh.commands_enabled = true in client mode needs zenoh.auth.user + password_file (the robot's login)"
            " and zenoh.router_acl = true (the routers enforce the access control on robot/<id>/cmd/**)"
        )


def is_loopback(endpoint: str) -> bool:
    """An endpoint only this machine can reach: an IP on 127.0.0.0/8 or ::1, localhost, or a unix socket."""
    proto, _, address = endpoint.partition("/")
    if proto == "unixsock-stream":
        return True
    host = address.split("#", 1)[0].rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# --------------------------------------------------------------------------- files
def read_password(path: Path) -> str:
    """The first line of ``path``, stripped; ZenohConfigError if missing or empty."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ZenohConfigError(f"zenoh.auth.password_file: cannot read {path}: {exc.strerror}") from exc
    lines = text.splitlines()
    password = lines[0].strip() if lines else ""
    if not password:
        raise ZenohConfigError(f"zenoh.auth.password_file: {path} is empty")
    return password


def read_dictionary_users(path: Path) -> list[str]:
    """User names in a zenoh 'user:password' dictionary file; ZenohConfigError names a bad line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ZenohConfigError(f"zenoh.auth.dictionary_file: cannot read {path}: {exc.strerror}") from exc
    users = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep or not _USER_RE.match(user) or not password:
            raise ZenohConfigError(
                f"zenoh.auth.dictionary_file: {path} line {number} is not 'user:password'"
            )
        users.append(user)
    if not users:
        raise ZenohConfigError(f"zenoh.auth.dictionary_file: {path} has no users")
    return users


# --------------------------------------------------------------------------- builders
def access_control(robot_id: str, operators: list[str]) -> dict[str, Any]:
    """The zenoh ``access_control`` section: default deny, telemetry for all, commands for operators.

    Zenoh checks a declaration's key expression for inclusion in a rule's key expressions, so a
    subscriber must ask for keys inside what is allowed: ``robot/<id>/**``, ``robot/<id>/state``;
    subscribing is allowed on all of ``robot/**`` (it lets routers and fleet subscribers declare
    ``robot/*/state``), while the only data this robot sends is its own telemetry.
    """
    own = f"robot/{robot_id}"
    topic_keys = [telemetry_key(robot_id, t) for t in TELEMETRY] + [f"robot/*/{t}" for t in TELEMETRY]
    rules = [
        {
            "id": "telemetry-subscribe",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber"],
            "key_exprs": ["robot/**"],
        },
        {
            "id": "telemetry-publish",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put"],
            "key_exprs": [f"{own}/**"],
        },
        {
            "id": "telemetry-latest-query",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["query"],
            "key_exprs": topic_keys,
        },
        {
            "id": "telemetry-latest-reply",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["reply", "declare_queryable"],
            "key_exprs": topic_keys,
        },
        {
            "id": "commands-query",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["query"],
            "key_exprs": [f"{own}/cmd/**"],
        },
        {
            "id": "commands-reply",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["reply", "declare_queryable"],
            "key_exprs": [f"{own}/cmd/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": "authenticated"}]
    policies = [
        {
            "rules": ["telemetry-subscribe", "telemetry-publish", "telemetry-latest-query", "telemetry-latest-reply"],
            "subjects": ["authenticated"],
        }
    ]
    if operators:
        subjects.append({"id": "operators", "usernames": list(operators)})
        policies.append({"rules": ["commands-query", "commands-reply"], "subjects": ["operators"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _base(mode: str, multicast: bool) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    return conf


def _insert(conf: zenoh.Config, key: str, value: Any, config_key: str) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh raises its own ZError/ValueError types
        raise ZenohConfigError(f"{config_key}: zenoh refused {value!r}: {exc}") from exc


def session_config(cfg: ZenohConfig) -> zenoh.Config:
    """The robot's zenoh session configuration; reads the auth files (ZenohConfigError if unusable)."""
    conf = _base(cfg.mode, cfg.multicast_scouting)
    if cfg.mode == "peer":
        _insert(conf, "listen/endpoints", list(cfg.listen), "zenoh.listen")
    _insert(conf, "transport/link/tx/lease", round(cfg.lease * 1000.0), "zenoh.lease")
    connect = list(cfg.connect) + list(cfg.routers)
    if connect:
        _insert(conf, "connect/endpoints", connect, "zenoh.connect")
    if cfg.auth is not None:
        usrpwd: dict[str, str] = {}
        if cfg.auth.dictionary_file is not None:
            read_dictionary_users(cfg.auth.dictionary_file)
            usrpwd["dictionary_file"] = str(Path(cfg.auth.dictionary_file).resolve())
        if cfg.auth.user is not None and cfg.auth.password_file is not None:
            usrpwd["user"] = cfg.auth.user
            usrpwd["password"] = read_password(cfg.auth.password_file)
        _insert(conf, "transport/auth/usrpwd", usrpwd, "zenoh.auth")
    if cfg.acl is not None:
        _insert(conf, "access_control", access_control(cfg.robot_id, list(cfg.acl.operators)), "zenoh.acl")
    return conf


def client_config(
    connect: list[str],
    user: str | None = None,
    password: str | None = None,
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """A client session (robotctl, tests, dashboards) connecting to ``connect``."""
    _check_endpoints("connect", connect)
    if not connect and not multicast_scouting:
        raise ZenohConfigError("connect: give at least one endpoint (or enable multicast scouting)")
    if (user is None) != (password is None):
        raise ZenohConfigError("user and password go together")
    conf = _base("client", multicast_scouting)
    if connect:
        _insert(conf, "connect/endpoints", connect, "connect")
    if user is not None:
        _insert(conf, "transport/auth/usrpwd", {"user": user, "password": password}, "user/password")
    return conf


def router_config(listen: list[str]) -> zenoh.Config:
    """A zenoh router listening on ``listen`` (fleet hub; also what the tests run)."""
    _check_endpoints("listen", listen)
    conf = _base("router", False)
    _insert(conf, "listen/endpoints", listen, "listen")
    return conf
