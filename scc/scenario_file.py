"""Reading a scenario file: strict YAML (no aliases, no duplicate keys, at most
:data:`MAX_CONFIG_BYTES`, UTF-8) into a mapping, over the files its ``base:`` names; every problem a
:class:`~scc.schema.ConfigError` naming the file. Validation is :mod:`scc.config`'s."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .schema import ConfigError

MAX_CONFIG_BYTES = 1 << 20


class StrictLoader(yaml.SafeLoader):
    """YAML without aliases (an alias bomb expands to gigabytes) and without duplicate keys
    (the second silently wins in plain YAML)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f"aliases (*name) are not supported (line {mark.line + 1})")
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                raise yaml.YAMLError(f"unhashable mapping key (line {key_node.start_mark.line + 1})") from None
            if duplicate:
                raise yaml.YAMLError(f"duplicate key {key!r} (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str) -> Any:
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


def parse_value(text: str) -> Any:
    try:
        return parse_yaml(text)
    except yaml.YAMLError:
        return text


def deep_merge(base: dict, top: dict) -> dict:
    """``top`` over ``base``: mappings merged key by key, anything else (lists too) replaced."""
    out = dict(base)
    for key, value in top.items():
        out[key] = (deep_merge(out[key], value) if isinstance(value, dict)
                    and isinstance(out.get(key), dict) else value)
    return out


MAX_BASE_DEPTH = 4


def read_mapping(path: Path, depth: int = 0) -> dict:
    """The YAML mapping of ``path`` over the files its ``base:`` names (relative to it)."""
    data = read_yaml(path)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: base: expected the path of a scenario file, got {base!r}")
    if depth >= MAX_BASE_DEPTH:
        raise ConfigError(f"{path}: base: more than {MAX_BASE_DEPTH} files deep (a cycle?)")
    return deep_merge(read_mapping(path.parent / base, depth + 1), data)


def read_yaml(path: Path) -> dict:
    """The top-level mapping of YAML file ``path``; ConfigError naming it otherwise."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a scenario file") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES} bytes; not a scenario file")
    try:
        data = parse_yaml(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start})") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data
