"""Every numeric key of the robotd configuration refuses inf, -inf, nan and numeric strings.

The keys are found by walking the configuration schema (`DaemonConfig` and every model nested in
it, lists and tuples included), so a key added later is covered without editing this test.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any

import pytest
from pydantic import BaseModel

from robotd.service.config import ConfigError, DaemonConfig, load_config, parse_config

BASE: dict[str, Any] = {"workspace": {"x_min": 0.0, "x_max": 20.0, "y_min": 0.0, "y_max": 20.0}}


def _models(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def _kinds(annotation: Any) -> set[type]:
    """The scalar types an annotation admits (int, float, str, ...), through unions and containers."""
    if annotation in (int, float, str, bool):
        return {annotation}
    out: set[type] = set()
    for arg in typing.get_args(annotation):
        out |= _kinds(arg)
    return out


def _is_container(annotation: Any, kind: type) -> bool:
    origin = typing.get_origin(annotation)
    if origin is kind:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_is_container(a, kind) for a in typing.get_args(annotation))
    return False


def numeric_keys(model: type[BaseModel] = DaemonConfig, path: tuple[Any, ...] = ()) -> list[tuple[tuple[Any, ...], bool]]:
    """(path, accepts_strings) of every numeric leaf; list and tuple fields are entered at index 0."""
    out: list[tuple[tuple[Any, ...], bool]] = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        here = (*path, name)
        if _is_container(ann, list) or _is_container(ann, tuple):
            here = (*here, 0)
        subs = _models(ann)
        if subs:
            for sub in subs:
                out.extend(numeric_keys(sub, here))
            continue
        kinds = _kinds(ann)
        if kinds & {int, float}:
            if _is_container(ann, dict):
                here = (*here, "probe")
            out.append((here, str in kinds))
    return out


KEYS = numeric_keys()


def _key_text(path: tuple[Any, ...]) -> str:
    return ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in path).replace(".[", "[")


def _with(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    """BASE with `value` at `path`; lists and tuples on the way start from the default configuration's."""
    data: dict[str, Any] = {k: dict(v) if isinstance(v, dict) else v for k, v in BASE.items()}
    node: Any = data
    for i, part in enumerate(path[:-1]):
        if isinstance(node, dict) and part not in node:
            node[part] = _default_at(path[: i + 1]) if isinstance(path[i + 1], int) else {}
        node = node[part]
    node[path[-1]] = value
    return data


def _default_at(path: tuple[Any, ...]) -> list[Any]:
    value: Any = DaemonConfig(**BASE).model_dump(mode="json")
    for part in path:
        value = value[part]
    return list(value)


def test_the_schema_walk_finds_every_numeric_key() -> None:
    assert len(KEYS) >= 150, len(KEYS)  # the issue counted 117 keys that took inf
    texts = {_key_text(p) for p, _ in KEYS}
    for key in ("motors.heartbeat_timeout", "motors.velocity_limit", "planning.global_planner.mpa.population",
                "ultrasonic.sensors[0].mount.x", "perception.camera.segmentation.prior_bgr[0]", "control.rate_hz"):
        assert key in texts


@pytest.mark.parametrize(("path", "takes_strings"), KEYS, ids=[_key_text(p) for p, _ in KEYS])
def test_every_numeric_key_refuses_inf_nan_and_numeric_strings(path: tuple[Any, ...], takes_strings: bool) -> None:
    key = _key_text(path)
    bad: list[Any] = [math.inf, -math.inf, math.nan]
    if not takes_strings:
        bad += ["5", "Infinity", True]
    for value in bad:
        with pytest.raises(ConfigError) as err:
            parse_config(_with(path, value), "t.toml")
        assert key in str(err.value), (value, str(err.value))


def test_toml_inf_and_nan_literals_are_refused(tmp_path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('[workspace]\nx_min = 0.0\nx_max = 20.0\ny_min = 0.0\ny_max = 20.0\n[motors]\nheartbeat_timeout = inf\n'
                    '[planning.robot]\nv_max = nan\n')
    with pytest.raises(ConfigError, match=r"motors\.heartbeat_timeout = inf: expected a finite number.*planning\.robot"
                                          r"\.v_max = nan"):
        load_config(path)


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ({"planning": {"global_planner": {"mpa": {"population": 1_000_000_000}}}}, "population"),
        ({"planning": {"dwa": {"v_resolution": 1e-6}}}, "candidates"),
        ({"planning": {"dwa": {"rollout_dt": 1e-4}}}, "rollout steps"),
        ({"planning": {"global_planner": {"grid_resolution": 1e-4}}}, "cells"),
        ({"planning": {"local": {"mpa": {"population": 500, "iterations": 500}}}}, "evaluations every cycle"),
        ({"perception": {"tracker": {"max_tracks": 10_000_000}}}, "max_tracks"),
        ({"camera": {"frame_width": 1_000_000}}, "frame_width"),
        ({"ultrasonic": {"read_chunk": 1 << 30}}, "read_chunk"),
        ({"planning": {"global_planner": {"waypoints": 10_000}}}, "waypoints"),
        ({"planning": {"dwa": {"horizon": 1e6}}}, "horizon"),
    ],
)
def test_sizes_that_could_exhaust_cpu_or_memory_are_bounded(section: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_config({**BASE, **section})


def test_strict_mode_still_takes_toml_arrays_paths_and_enums() -> None:
    cfg = parse_config({**BASE, "perception": {"camera": {"segmentation": {"prior_bgr": [10, 20, 30]}}},
                        "sim": {"seed": 3}, "camera": {"source": "/dev/video0"}})
    assert cfg.perception.camera.segmentation.prior_bgr == (10, 20, 30)
    load_config("config.toml")
