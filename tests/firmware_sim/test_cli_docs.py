"""docs/firmware-sim.md documents every command-line option, every fault kind and every SimRigConfig key."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_sim.cli import build_parser
from firmware_sim.rig import FAULT_KINDS, SimRigConfig

DOC = (Path(__file__).resolve().parents[2] / "docs" / "firmware-sim.md").read_text()
OPTIONS = [o for a in build_parser()._actions for o in a.option_strings if o.startswith("--") and o != "--help"]


@pytest.mark.parametrize("option", OPTIONS)
def test_every_option_is_documented(option: str) -> None:
    assert f"`{option}" in DOC


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_every_fault_kind_is_documented(kind: str) -> None:
    assert f"| `{kind}` |" in DOC


@pytest.mark.parametrize("key", list(SimRigConfig.model_fields))
def test_every_rig_config_key_is_documented(key: str) -> None:
    assert f"`{key}`" in DOC
