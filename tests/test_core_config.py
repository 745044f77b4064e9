"""The config edge: unknown keys, wrong types and out-of-range values are errors naming the key."""
from dataclasses import dataclass, field
from typing import Literal

import pytest

from rsm_graph.config import describe, from_dict, load_yaml, to_dict
from rsm_graph.errors import ConfigError


@dataclass(frozen=True)
class Inner:
    radius: float = field(default=5.0, metadata=dict(min=0.0, help="search radius, m"))
    mode: Literal["a", "b"] = field(default="a", metadata=dict(help="mode"))


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    iterations: int = field(default=10, metadata=dict(min=1, help="max iterations"))
    enabled: bool = True
    inner: Inner = field(default_factory=Inner)
    scale: float | None = None


def test_defaults_and_nested_values():
    cfg = from_dict(Outer, {"iterations": 3, "inner": {"radius": 2}})
    assert cfg.iterations == 3 and cfg.inner.radius == 2.0 and isinstance(cfg.inner.radius, float)
    assert cfg.inner.mode == "a"
    assert to_dict(cfg)["inner"] == {"radius": 2.0, "mode": "a"}


def test_unknown_key_lists_valid_ones():
    with pytest.raises(ConfigError) as exc:
        from_dict(Outer, {"inner": {"raduis": 1}})
    msg = str(exc.value)
    assert "inner.raduis" in msg and "radius" in msg and "mode" in msg


@pytest.mark.parametrize("data,needle", [
    ({"iterations": "3"}, "iterations: expected an integer"),
    ({"iterations": 2.5}, "iterations: expected an integer"),
    ({"enabled": 1}, "enabled: expected true or false"),
    ({"iterations": 0}, "below the minimum"),
    ({"inner": {"mode": "c"}}, "inner.mode"),
    ({"inner": 3}, "inner: expected a mapping"),
    ({"scale": "big"}, "scale"),
])
def test_wrong_types_and_ranges(data, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        from_dict(Outer, data)


def test_optional_accepts_null():
    assert from_dict(Outer, {"scale": None}).scale is None
    assert from_dict(Outer, {"scale": 2}).scale == 2.0


def test_load_yaml_errors_name_file_and_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: 1\nb: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:\d+: invalid YAML"):
        load_yaml(bad)
    with pytest.raises(ConfigError, match="no such config file"):
        load_yaml(tmp_path / "missing.yaml")
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a mapping"):
        load_yaml(lst)


def test_describe_lists_every_leaf_with_help():
    rows = {r[0]: r for r in describe(Outer)}
    assert set(rows) == {"name", "iterations", "enabled", "inner.radius", "inner.mode", "scale"}
    assert rows["inner.radius"][2] == 5.0 and rows["inner.radius"][3] == "search radius, m"
