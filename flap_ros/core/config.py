"""Strict YAML configuration: YAML mappings into frozen dataclasses.

Every loader in flap_ros goes through :func:`from_mapping`. It rejects, with an error that names
the file and the dotted key:

- an unknown (for example misspelt) key,
- a missing key that has no default,
- a value of the wrong type (``bool`` is not accepted where a number is expected),
- a value outside its physical range, declared per field with :func:`field_spec`
  (``positive``, ``nonnegative``, ``minimum``/``maximum``, ``finite``).

Pure Python + PyYAML + numpy; no ROS import.
"""
from __future__ import annotations

import collections.abc
import copy
import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Mapping

import yaml


class ConfigError(ValueError):
    """A configuration value is missing, unknown, mistyped or non-physical.

    Attributes
    ----------
    source : str
        File (or other source) the value came from.
    key : str
        Dotted key of the offending entry, e.g. ``morphology.body_mass_kg``.
    """

    def __init__(self, source: str, key: str, message: str):
        self.source = str(source)
        self.key = key
        self.message = message
        # a problem of the whole document (no key) names the file alone: "FILE: expected a mapping, got list"
        where = self.source or "configuration"
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


def finite_number(name: str, value: Any, error: type[Exception] = ValueError) -> float:
    """``value`` as a finite float, else ``error`` naming ``name`` (the one check of a numeric argument)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {value!r}")
    return v


def field_spec(default: Any = dataclasses.MISSING, *, positive: bool = False,
               nonnegative: bool = False, minimum: float | None = None,
               maximum: float | None = None, doc: str = "", default_factory: Any = dataclasses.MISSING,
               choices: tuple | None = None):
    """A dataclass field with range checks used by :func:`from_mapping`.

    For sequences the checks apply element-wise.
    """
    meta = {"positive": positive, "nonnegative": nonnegative, "minimum": minimum,
            "maximum": maximum, "doc": doc, "choices": choices}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``1e-3`` (PyYAML's 1.1 rules make them strings)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file; a syntax error is reported as :class:`ConfigError` naming the file.

    Numbers follow YAML 1.2 (``1e-3`` is a float, not a string). The file is read every time; a text read
    before is not parsed again (a copy of its document is returned: the runs of a batch load the same few
    files per run).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read file ({exc.strerror})") from exc
    if text in _PARSED:
        return copy.deepcopy(_PARSED[text])
    try:
        doc = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "", f"invalid YAML: {exc}") from exc
    if len(text) <= _PARSED_MAX_CHARS:
        while len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED), None), None)        # oldest first (another thread may pop too)
        _PARSED[text] = doc
    return copy.deepcopy(doc)


#: documents parsed by :func:`load_yaml`, by their text (oldest dropped first)
_PARSED: dict = {}
_PARSED_MAX = 32
_PARSED_MAX_CHARS = 1 << 20


def load_config(cls: type, path: str | Path, section: str | None = None):
    """Load ``path`` (optionally only its top-level ``section``) into dataclass ``cls``."""
    data = load_yaml(path)
    prefix = ""
    if section is not None:
        if not isinstance(data, Mapping) or section not in data:
            raise ConfigError(str(path), section, "missing section")
        data = data[section]
        prefix = section
    return from_mapping(cls, data, source=str(path), prefix=prefix)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else str(key)


def _check_range(value: Any, meta: Mapping, source: str, key: str) -> None:
    if isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            _check_range(v, meta, source, f"{key}[{i}]")
        return
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise ConfigError(source, key, f"{value!r} is not one of {list(meta['choices'])}")
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return
    if not math.isfinite(value):
        raise ConfigError(source, key, f"must be finite, got {value!r}")
    if meta.get("positive") and not value > 0:
        raise ConfigError(source, key, f"must be > 0 (physical), got {value!r}")
    if meta.get("nonnegative") and not value >= 0:
        raise ConfigError(source, key, f"must be >= 0 (physical), got {value!r}")
    if meta.get("minimum") is not None and value < meta["minimum"]:
        raise ConfigError(source, key, f"must be >= {meta['minimum']}, got {value!r}")
    if meta.get("maximum") is not None and value > meta["maximum"]:
        raise ConfigError(source, key, f"must be <= {meta['maximum']}, got {value!r}")


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, source, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(source, key, f"value {value!r} matches none of {args}")
    if typing.get_origin(tp) is typing.Literal:
        if value not in args:
            raise ConfigError(source, key, f"{value!r} is not one of {list(args)}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, key)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"expected a list, got {type(value).__name__}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(source, key, f"expected {len(args)} items, got {len(value)}")
            return tuple(_convert(a, v, source, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        elem = args[0] if args else Any
        return tuple(_convert(elem, v, source, f"{key}[{i}]") for i, v in enumerate(value))
    if origin in (dict, Mapping, collections.abc.Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a mapping, got {type(value).__name__}")
        vt = args[1] if len(args) == 2 else Any
        return types.MappingProxyType({k: _convert(vt, v, source, _join(key, k)) for k, v in value.items()})
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {type(value).__name__} {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {type(value).__name__} {value!r}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true/false, got {type(value).__name__} {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {type(value).__name__} {value!r}")
        return value
    raise ConfigError(source, key, f"unsupported field type {tp!r}")


def from_mapping(cls: type, data: Any, source: str = "<config>", prefix: str = ""):
    """Build frozen dataclass ``cls`` from a mapping, strictly (see module docstring)."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix, f"expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        known = ", ".join(sorted(fields))
        raise ConfigError(source, _join(prefix, str(unknown[0])), f"unknown key (allowed: {known})")
    kwargs = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(source, key, "missing required key")
            continue
        value = _convert(hints[name], data[name], source, key)
        _check_range(value, f.metadata, source, key)
        kwargs[name] = value
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(source, prefix, str(exc)) from exc
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(source, prefix, str(exc)) from exc
    return obj


def to_mapping(obj: Any) -> Any:
    """Plain-python (YAML/JSON-ready) form of a config dataclass."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, Mapping):
        return {k: to_mapping(v) for k, v in obj.items()}
    return obj
