"""README.md and docs/service.md document every telemetry key, every message field and every config key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from robotd.service import commands, messages, zenoh_config

ROOT = Path(__file__).resolve().parents[2]
# the reference tables live in the README; the rest in docs/service.md
DOC = (ROOT / "README.md").read_text() + (ROOT / "docs" / "service.md").read_text()


def _models() -> list[type[BaseModel]]:
    roots: list[type[BaseModel]] = [
        *messages.TELEMETRY.values(),
        *messages.COMMANDS.values(),
        messages.CommandReply,
        zenoh_config.ZenohConfig,
        zenoh_config.ZenohAuth,
        zenoh_config.ZenohAcl,
        commands.GoalPolicy,
        commands.Workspace,
    ]
    out: list[type[BaseModel]] = []
    pending = list(roots)
    while pending:
        model = pending.pop()
        if model in out:
            continue
        out.append(model)
        for field in model.model_fields.values():
            for t in re.findall(r"\b(\w+)\b", str(field.annotation)):
                nested = getattr(messages, t, None)
                if isinstance(nested, type) and issubclass(nested, BaseModel):
                    pending.append(nested)
    return out


@pytest.mark.parametrize("topic", list(messages.TELEMETRY))
def test_every_telemetry_key_is_documented(topic: str) -> None:
    assert f"`robot/<id>/{topic}`" in DOC


@pytest.mark.parametrize("name", list(messages.COMMANDS))
def test_every_command_key_is_documented(name: str) -> None:
    assert f"`robot/<id>/cmd/{name}`" in DOC


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.__name__)
def test_every_field_is_documented(model: type[BaseModel]) -> None:
    missing = [name for name in model.model_fields if f"| `{name}` |" not in DOC]
    assert not missing, f"{model.__name__}: fields not in README.md or docs/service.md: {missing}"


def test_every_event_kind_and_mode_is_documented() -> None:
    from typing import get_args

    for value in (*get_args(messages.EventKind), *(m.value for m in messages.Mode)):
        assert f"`{value}`" in DOC, value
