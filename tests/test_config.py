"""Typed configs from composed mappings: defaults kept, unknown keys and bad types refused."""

from dataclasses import dataclass, field

import pytest

from pgmt.config import ConfigError, from_mapping, to_mapping


@dataclass
class Inner:
    weight: float = 1.0
    group: str = "aux"


@dataclass
class Outer:
    n: int = 4
    ranges: tuple[float, float] = (0.5, 1.5)
    terms: dict[str, Inner] = field(default_factory=lambda: {"a": Inner()})
    names: list[str] = field(default_factory=list)
    path: str | None = None
    inner: Inner = field(default_factory=Inner)


def test_roundtrip_keeps_values_and_types():
    cfg = Outer(n=2, ranges=(0.1, 0.2), terms={"b": Inner(2.0, "upper")}, path="x")
    back = from_mapping(Outer, to_mapping(cfg))
    assert back == cfg
    assert isinstance(back.ranges, tuple) and isinstance(back.terms["b"], Inner)


def test_partial_mapping_keeps_defaults_and_ints_become_floats():
    cfg = from_mapping(Outer, {"inner": {"weight": 3}})
    assert cfg.inner.weight == 3.0 and isinstance(cfg.inner.weight, float)
    assert cfg.n == 4 and cfg.inner.group == "aux"


def test_unknown_key_is_named_with_its_path():
    with pytest.raises(ConfigError, match=r"unknown config key 'env\.inner\.wieght'.*weight"):
        from_mapping(Outer, {"inner": {"wieght": 1.0}}, path="env")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"n": 1.5}, "'n' must be an integer"),
        ({"n": True}, "'n' must be an integer"),
        ({"ranges": [1.0]}, "'ranges' needs 2 items"),
        ({"terms": {"a": {"weight": "x"}}}, r"'terms\.a\.weight' must be a number"),
        ({"names": "abc"}, "'names' must be a list"),
    ],
)
def test_bad_values_are_refused(data, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(Outer, data)
