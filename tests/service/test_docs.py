"""docs/ document every telemetry key, message field and command; the generated reference matches the models."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from robotd.service import commands, messages, zenoh_config

ROOT = Path(__file__).resolve().parents[2]
# the generated reference tables, the hand-written explanations, the service page
DOCS = ("docs/reference/telemetry.md", "docs/reference/config.md", "docs/telemetry.md", "docs/service.md")
DOC = "".join((ROOT / name).read_text() for name in DOCS)


def _generator():  # scripts/gen_reference.py, imported from its path
    spec = importlib.util.spec_from_file_location("gen_reference", ROOT / "scripts" / "gen_reference.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generated_reference_matches_the_models() -> None:
    gen = _generator()
    for path, text in ((gen.CONFIG_MD, gen.config_reference()), (gen.TELEMETRY_MD, gen.telemetry_reference())):
        assert path.read_text() == text, f"{path.relative_to(ROOT)} is out of date: run scripts/gen-reference"


def test_the_sync_check_can_fail(tmp_path: Path) -> None:
    gen = _generator()
    gen.CONFIG_MD = tmp_path / "config.md"
    gen.TELEMETRY_MD = tmp_path / "telemetry.md"
    assert gen.main([]) == 0 and gen.main(["--check"]) == 0
    gen.CONFIG_MD.write_text(gen.CONFIG_MD.read_text().replace("`robot_id`", "`robot_name`"))
    assert gen.main(["--check"]) == 1


def test_the_readme_is_a_guide() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme) < 15_000
    for pointer in ("scripts/demo", "scripts/test", "docs/deploy.md", "docs/reference/config.md",
                    "docs/reference/telemetry.md", "docs/results.md"):
        assert pointer in readme, pointer
    for name in ("deploy", "configuration", "telemetry", "wiring", "benchmarks", "service", "daemon"):
        assert (ROOT / "docs" / f"{name}.md").is_file(), name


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
    missing = [name for name in model.model_fields if not re.search(rf"\| `(?:[\w.]+\.)?{name}` \|", DOC)]
    assert not missing, f"{model.__name__}: fields not in {', '.join(DOCS)}: {missing}"


def test_every_event_kind_and_mode_is_documented() -> None:
    from typing import get_args

    for value in (*get_args(messages.EventKind), *(m.value for m in messages.Mode)):
        assert f"`{value}`" in DOC, value
