"""Trainer configurations: one frozen dataclass each, and the command line generated from it.

A configuration class documents each field once, in its docstring's ``Attributes:`` section
(``name: text``, or ``a, b: text`` for several), and writes each default once, in the class. The
command line of a trainer is

* a handful of typed flags for the fields a person actually types (``flags``; a nested field
  ``hyper.episodes`` becomes ``--episodes``), each with the field's doc and default as help;
* ``--set KEY=VALUE`` (repeatable) for every other field, nested ones dotted; ``VALUE`` is read
  as a TOML value (``3``, ``1e-3``, ``true``, ``["a", "b"]``, ``{x = 1}``), else taken as a bare
  string; ``none`` sets an optional field to None;
* ``--preset NAME`` where the trainer has presets: a TOML file of ``[NAME]`` tables whose keys
  are settings like ``--set``'s (presets are data: a measured configuration is a preset, not a
  code path).

The value of a field is its default, then the preset's, then an explicit flag's, then ``--set``'s.
Unknown keys and values of the wrong type (a NaN or infinite number included) raise
:class:`ConfigError` naming the key and value;
the range of each value is checked by the configuration's own ``validate``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A setting is unknown or has a value of the wrong type; the message names both."""


# -- reading a configuration class ---------------------------------------------------------------


@cache
def check_integer(cfg: Any, name: str, low: int, high: int | None, error: type[ValueError]) -> None:
    """``cfg.name`` must be an integer (not a bool) in ``[low, high]`` (no upper bound for None);
    else ``error`` naming the field and its value."""
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low or (high is not None and v > high):
        where = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise error(f"{name} {v!r}: must be an integer {where}")


def field_docs(cls: type) -> dict[str, str]:
    """``field -> doc`` from the ``Attributes:`` section of ``cls``'s docstring."""
    docs: dict[str, str] = {}
    lines = (cls.__doc__ or "").splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes:")
    except StopIteration:
        return docs
    indent, current = None, []
    for line in lines[start + 1 :]:
        if not line.strip():
            continue
        width = len(line) - len(line.lstrip())
        if indent is None:
            indent = width
        if width < indent:
            break
        match = re.match(r"\s*([\w, ]+):\s*(.*)", line) if width == indent else None
        if match:
            current = [n.strip() for n in match.group(1).split(",")]
            for name in current:
                docs[name] = match.group(2).strip()
        else:
            for name in current:
                docs[name] = f"{docs[name]} {line.strip()}"
    return docs


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _field(cls: type, key: str) -> tuple[type, str, Any]:
    """``(owner class, field name, type)`` of a dotted key; :class:`ConfigError` if unknown."""
    owner = cls
    parts = key.split(".")
    for depth, part in enumerate(parts):
        names = [f.name for f in dataclasses.fields(owner)]
        if part not in names:
            raise KeyError(".".join(parts[: depth + 1]))
        hint = _hints(owner)[part]
        if depth == len(parts) - 1:
            return owner, part, hint
        if not (isinstance(hint, type) and dataclasses.is_dataclass(hint)):
            raise KeyError(".".join(parts[: depth + 2]))
        owner = hint
    raise KeyError(key)


def settable_keys(cls: type, prefix: str = "") -> list[str]:
    """Every key ``--set`` accepts, nested ones dotted."""
    keys = []
    for f in dataclasses.fields(cls):
        hint = _hints(cls)[f.name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            keys += settable_keys(hint, f"{prefix}{f.name}.")
        else:
            keys.append(prefix + f.name)
    return keys


def _default(cls: type, key: str) -> Any:
    value: Any = cls()
    for part in key.split("."):
        value = getattr(value, part)
    return value


# -- values --------------------------------------------------------------------------------------


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML if it parses, ``None`` for ``none``, else the bare string."""
    if text.strip().lower() in ("none", "null"):
        return None
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def coerce(value: Any, hint: Any, key: str) -> Any:
    """``value`` as the field type ``hint`` (int, float, str, bool, tuples, dicts, unions, None)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        members = typing.get_args(hint)
        if value is None and type(None) in members:
            return None
        finite = None
        for member in members:
            if member is type(None):
                continue
            try:
                return coerce(value, member, key)
            except ConfigError as exc:
                finite = exc if "finite" in str(exc) else finite
        if finite is not None:
            raise finite
        raise ConfigError(f"setting {key} = {value!r}: expected {' or '.join(_type_name(m) for m in members)}")
    if origin is tuple:
        items = [s.strip() for s in value.split(",") if s.strip()] if isinstance(value, str) else value
        if not isinstance(items, list | tuple):
            raise ConfigError(f"setting {key} = {value!r}: expected a list")
        args = typing.get_args(hint)
        item_hint = args[0] if args else Any
        return tuple(coerce(v, item_hint, key) for v in items)
    if origin is dict or hint is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"setting {key} = {value!r}: expected a table such as {{key = value}}")
        return dict(value)
    if hint is Any:
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"setting {key} = {value!r}: expected true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"setting {key} = {value!r}: expected an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"setting {key} = {value!r}: expected a number")
        if not math.isfinite(value):
            raise ConfigError(f"setting {key} = {value!r}: expected a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"setting {key} = {value!r}: expected a string")
        return value
    if isinstance(value, hint):
        return value
    raise ConfigError(f"setting {key} = {value!r}: expected {_type_name(hint)}")


def with_settings(cfg: Any, settings: Mapping[str, Any], source: str = "setting") -> Any:
    """A copy of ``cfg`` with ``settings`` applied: dotted keys, or nested tables for nested
    configurations (``{"hyper": {"alpha": 1e-3}}``); values are coerced to the field types."""
    cls = type(cfg)
    for key, value in _flat_settings(cls, settings).items():
        try:
            _, _, hint = _field(cls, key)
        except KeyError as missing:
            raise ConfigError(
                f"{source} {key} = {value!r}: no setting {missing.args[0]!r} (known: {', '.join(settable_keys(cls))})"
            ) from None
        cfg = _replace_path(cfg, key.split("."), coerce(value, hint, key))
    return cfg


def _flat_settings(cls: type, settings: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables of nested configurations as dotted keys (a table for a ``dict`` field stays a value)."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        try:
            _, _, hint = _field(cls, prefix + key)
        except KeyError:
            hint = None
        nested = isinstance(hint, type) and dataclasses.is_dataclass(hint)
        if nested and isinstance(value, Mapping):
            out |= _flat_settings(cls, value, f"{prefix}{key}.")
        else:
            out[prefix + key] = value
    return out


def _replace_path(obj: Any, parts: list[str], value: Any) -> Any:
    if len(parts) == 1:
        return dataclasses.replace(obj, **{parts[0]: value})
    inner = _replace_path(getattr(obj, parts[0]), parts[1:], value)
    return dataclasses.replace(obj, **{parts[0]: inner})


# -- dictionaries ----------------------------------------------------------------------------------


def config_to_dict(cfg: Any) -> dict:
    """A JSON-able dict of a configuration (tuples become lists)."""

    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        if isinstance(v, Mapping):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(cfg)


# -- presets ----------------------------------------------------------------------------------------


@cache
def _load_presets(path: str) -> dict[str, dict[str, Any]]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable presets file ({exc})") from None


def load_presets(path: str | Path) -> dict[str, dict[str, Any]]:
    """``name -> settings`` (dotted keys or nested tables) of a presets file."""
    return dict(_load_presets(str(path)))


# -- the command line -------------------------------------------------------------------------------


def _flag_name(key: str) -> str:
    return "--" + key.split(".")[-1].replace("_", "-")


def add_config_arguments(
    parser: argparse.ArgumentParser,
    cls: type,
    flags: Sequence[str] = (),
    presets: str | Path | None = None,
) -> None:
    """Add ``flags`` (dotted field keys), ``--set`` and, with a presets file, ``--preset``;
    the help epilog gains the table of every setting."""
    docs_of = {key: field_docs(_field(cls, key)[0]).get(key.split(".")[-1], "") for key in settable_keys(cls)}
    parser.set_defaults(_config_flags={})
    for key in flags:
        _, _, hint = _field(cls, key)
        default = _default(cls, key)
        kwargs: dict[str, Any] = {"default": None, "dest": f"cfg__{key}"}
        help_text = f"{docs_of[key]} (default {default!r})".replace("%", "%%")
        if hint is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["type"] = _arg_type(hint, key)
            kwargs["metavar"] = key.split(".")[-1].upper()
        parser.add_argument(_flag_name(key), help=help_text, **kwargs)
        parser.get_default("_config_flags")[key] = f"cfg__{key}"
    parser.add_argument(
        "--set", dest="cfg_set", action="append", default=[], metavar="KEY=VALUE",
        help="any setting listed below, e.g. --set hyper.gamma=0.95 (repeatable)",
    )
    if presets is not None:
        names = sorted(load_presets(presets))
        parser.add_argument("--preset", dest="cfg_preset", choices=names, default=None, help="named settings from " + Path(presets).name)
        parser.set_defaults(_config_presets=str(presets))
    table = "\n".join(f"  {k} = {_default(cls, k)!r}: {docs_of[k]}" for k in settable_keys(cls))
    parser.epilog = (parser.epilog or "") + "\nsettings (--set KEY=VALUE; default: doc):\n" + table.replace("%", "%%") + "\n"


def _arg_type(hint: Any, key: str):
    def convert(text: str) -> Any:
        try:
            return coerce(parse_value(text), hint, key)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = _type_name(hint)
    return convert


def config_from_args(cls: type, args: argparse.Namespace, base: Any | None = None) -> Any:
    """The configuration a parsed command line describes (see the module docstring); ``base``
    replaces the class defaults (e.g. hyperparameters read from a task file)."""
    cfg = cls() if base is None else base
    preset = getattr(args, "cfg_preset", None)
    if preset is not None:
        cfg = with_settings(cfg, load_presets(args._config_presets)[preset], f"--preset {preset}:")
    explicit = {
        key: getattr(args, dest)
        for key, dest in getattr(args, "_config_flags", {}).items()
        if getattr(args, dest) is not None
    }
    cfg = with_settings(cfg, explicit, "option")
    for item in getattr(args, "cfg_set", []):
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. --set seed=3")
        cfg = with_settings(cfg, {key.strip(): parse_value(text.strip())}, "--set")
    return cfg


def add_run_arguments(parser: argparse.ArgumentParser, out_help: str, resumable: bool = True) -> None:
    """The options of a trainer that writes a run folder (:class:`learners.runs.RunFolder`):
    ``--out``, ``--resume`` (only when ``resumable``; else ``args.resume`` is False) or
    ``--overwrite`` (not both), ``--no-progress``, ``--json``."""
    parser.add_argument("--out", type=Path, help=out_help)
    either = parser.add_mutually_exclusive_group()
    if resumable:
        either.add_argument("--resume", action="store_true", help="continue the run held by --out (same settings)")
    else:
        parser.set_defaults(resume=False)
    either.add_argument("--overwrite", action="store_true", help="replace the run held by --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
