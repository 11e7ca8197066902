"""Load and check configuration against the shipped defaults.

The defaults (`default.yaml` in this package) are the schema: an unknown key is an error naming the
file and the key, and a value must have the default's type. Nothing starts half-configured: every
error is raised before anything uses the config.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

Config = dict[str, Any]


class ConfigError(ValueError):
    """A configuration problem; the message names the source (file or flag), the key and the value."""


def defaults() -> Config:
    text = resources.files("vospoof_companion.config").joinpath("default.yaml").read_text()
    data = yaml.safe_load(text)
    assert isinstance(data, dict)
    return data


def load_config(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Config:
    """Defaults <- the YAML file at `path` <- `overrides` (dotted keys, e.g. {"detector.window": 15})."""
    return load_layers(defaults(), path, overrides)


def describe_source(path: str | Path | None, overrides: Mapping[str, Any] | None = None) -> str:
    """The configuration as a check's error names it: the file (or "defaults") and the keys the command
    line set, whose values are neither the file's nor the defaults' (an error in `--set
    detector.window=-3` once said "defaults: detector.window: got -3"). Keys only: the error says the
    value, and a value given there may be a secret (`mavlink.signing_passphrase`)."""
    base = str(path) if path is not None else "defaults"
    if not overrides:
        return base
    return f"{base}, with {', '.join(overrides)} from the command line"


def load_layers(
    schema: Config,
    path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    override_source: str = "command line",
) -> Config:
    """`schema` (defaults, modified in place and returned) <- a YAML file <- dotted-key overrides."""
    cfg = schema
    if path is not None:
        source = str(path)
        try:
            loaded = yaml.safe_load(Path(path).read_text())
        except OSError as e:
            raise ConfigError(f"{source}: cannot read: {e.strerror or e}") from e
        except UnicodeDecodeError as e:
            raise ConfigError(f"{source}: not a text (YAML) file: {e.reason} at byte {e.start}") from e
        except yaml.YAMLError as e:
            raise ConfigError(f"{source}: not valid YAML: {e}") from e
        except RecursionError as e:  # a crafted file (thousands of nested brackets), not a config
            raise ConfigError(f"{source}: nested too deep to be a config") from e
        if loaded is not None:
            if not isinstance(loaded, dict):
                raise ConfigError(
                    f"{source}: expected a mapping of sections at the top, got {type(loaded).__name__}"
                )
            _merge(cfg, loaded, source, "")
    for dotted, value in (overrides or {}).items():
        _merge(cfg, _nest(dotted, value), override_source, "")
    return cfg


def parse_set(items: list[str]) -> dict[str, Any]:
    """`--set key.sub=value` flags: the value is read as YAML (numbers, lists, true/false, null)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"command line: --set expects key=value, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(raw)
        except (yaml.YAMLError, RecursionError) as e:
            raise ConfigError(f"command line: --set {key}: not a valid value: {raw[:80]!r}") from e
    return out


def _nest(dotted: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _merge(base: dict[str, Any], new: Mapping[str, Any], source: str, prefix: str) -> None:
    for key, value in new.items():
        dotted = f"{prefix}{key}"
        if not isinstance(key, str) or key not in base:
            known = ", ".join(sorted(base)) or "none"
            raise ConfigError(f"{source}: unknown key '{dotted}' (known here: {known})")
        default = base[key]
        if isinstance(default, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{dotted}' must be a section (mapping), got {value!r}")
            _merge(default, value, source, dotted + ".")
            continue
        base[key] = _coerce(default, value, source, dotted)


def _coerce(default: Any, value: Any, source: str, dotted: str) -> Any:
    """Accept the default's type; ints where floats are expected; null where the default is null."""
    if value is None or default is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{source}: '{dotted}' must be true or false, got {value!r}")
    if isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{dotted}' must be a number, got {value!r}")
        if isinstance(default, int) and not isinstance(value, int):
            if float(value).is_integer():
                return int(value)
            raise ConfigError(f"{source}: '{dotted}' must be a whole number, got {value!r}")
        return value
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise ConfigError(f"{source}: '{dotted}' must be a string, got {value!r}")
    if isinstance(default, list):
        if isinstance(value, list):
            return copy.deepcopy(value)
        raise ConfigError(f"{source}: '{dotted}' must be a list, got {value!r}")
    return value
