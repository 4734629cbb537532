"""The leaf of warpquad's configuration: validation, strict dataclass loading, YAML, package paths.

Every module that reads YAML (the task schemas, tracks, the track generator, vehicles) imports
this one, and it imports nothing of warpquad's but the error types, so no import cycle can run
through it. A schema validates its own fields in `__post_init__` with `require(cond, "field",
why)`, naming the field by its name alone; `from_dict` adds the key path where the section sits
in the file (`race.generator[2].max_turn`), so one message names the key the user wrote.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from warpquad.errors import ConfigError, FieldError

CFG_DIR = Path(str(resources.files("warpquad") / "cfg"))
"""Task YAMLs (warpquad/cfg/<task>.yaml)."""
TRACK_DIR = CFG_DIR / "tracks"
"""Track YAMLs (warpquad/cfg/tracks/<track>.yaml)."""
ASSET_DIR = Path(str(resources.files("warpquad") / "assets"))
"""MJCF models and vehicle YAMLs (warpquad/assets/<vehicle>.xml, .yaml)."""


def require(cond: bool, key: str, msg: str) -> None:
    """Raise a FieldError naming `key` (relative to the schema that checks it) unless `cond`."""
    if not cond:
        raise FieldError(key, msg)


def _convert(value: Any, tp: Any, key: str, task: str | None = None) -> Any:
    """Convert a YAML value to the annotated type, or raise ConfigError naming `key`."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {type(value).__name__}")
        return from_dict(tp, value, prefix=key + ".", task=task)
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"invalid value for '{key}': {value!r} (choose from {list(typing.get_args(tp))})")
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        # int | list[int]: a list goes to the list member, anything else to the first.
        if isinstance(value, (list, tuple)):
            args = [a for a in args if typing.get_origin(a) is list] or args
        return _convert(value, args[0], key, task)
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {value!r}")
        (item_tp,) = typing.get_args(tp)
        return [_convert(v, item_tp, f"{key}[{i}]", task) for i, v in enumerate(value)]
    scalar = _SCALARS.get(tp)
    if scalar is None:
        raise ConfigError(f"'{key}': unsupported type {tp}")
    accepts, what = scalar
    if not accepts(value):
        raise ConfigError(f"'{key}' must be {what}, got {value!r}")
    if tp is float and not math.isfinite(value):
        raise ConfigError(f"'{key}' must be finite, got {value!r}")
    return float(value) if tp is float else value


# type -> (accepts the YAML value, what to call it in an error)
_SCALARS: dict[type, tuple[typing.Callable[[Any], bool], str]] = {
    bool: (lambda v: isinstance(v, bool), "true or false"),
    int: (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    float: (lambda v: isinstance(v, (int, float)) and not isinstance(v, bool), "a number"),
    str: (lambda v: isinstance(v, str), "a string"),
}


def from_dict(cls: type, data: dict, prefix: str = "", task: str | None = None) -> Any:
    """Build dataclass `cls` from a mapping, rejecting unknown keys; `prefix` is the mapping's key
    path in the file (added to every error), `task` names the schema in unknown-key errors. A class
    with a classmethod `expand_dict(data, prefix)` rewrites the mapping first."""
    expand = getattr(cls, "expand_dict", None)
    if expand is not None:  # a section that names defaults of its own (e.g. a generator preset)
        data = expand(data, prefix)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            where = f" for task '{task}'" if task else ""
            raise ConfigError(f"unknown config key '{prefix}{key}'{where} (known: {', '.join(sorted(names))})")
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.name not in data and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"missing config key '{prefix}{missing[0]}'")
    kwargs = {k: _convert(v, hints[k], prefix + k, task) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except FieldError as e:  # raised by cls's own checks: name the key where the file sets it
        raise FieldError(prefix + e.key, e.detail) from None


def to_dict(cfg: Any) -> dict:
    """A config as plain YAML-able data."""
    return dataclasses.asdict(cfg)


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading every exponent float as YAML 1.2 does (`1e-3`, `1.0e5`, `.5E3`):
    PyYAML follows YAML 1.1, which wants a dot and a signed exponent, and returns the others as strings."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"),
)


def load_yaml(text: Any) -> Any:
    """Parse YAML text or a stream as the config files are read (`_Loader`)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)


def read_yaml(path: Path) -> dict:
    """Read a YAML mapping, turning parse errors into one-line ConfigErrors."""
    try:
        with open(path) as f:
            data = load_yaml(f)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"malformed YAML in {path}: {str(e).splitlines()[0]}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data
