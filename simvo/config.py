"""Reading YAML config files (flight specs, missions, recipes, model presets) with one clear error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from simvo.errors import ConfigError


#: Largest YAML file simvo reads (flight specs, missions, recipes and presets are a few kB).
MAX_YAML_BYTES = 1 << 20
#: Most aliases (``*name``) in one YAML file, and most values it may expand to (aliases followed):
#: a "billion laughs" file of a few hundred bytes expands to 10^9 values.
MAX_YAML_ALIASES = 100
MAX_YAML_VALUES = 100_000


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that counts aliases while composing (:data:`MAX_YAML_ALIASES`)."""

    aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_YAML_ALIASES:
                raise _TooBig(f"more than {MAX_YAML_ALIASES} aliases (*name)")
        return super().compose_node(parent, index)


class _TooBig(Exception):
    pass


def _expanded_values(node, memo: dict, active: set) -> int:
    """Values the composed YAML node stands for with every alias expanded, counted without expanding."""
    key = id(node)
    if key in memo:
        return memo[key]
    if key in active:
        raise _TooBig("a recursive alias")
    active.add(key)
    n = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            n += _expanded_values(child, memo, active)
            if n > MAX_YAML_VALUES:
                break
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            n += _expanded_values(k, memo, active) + _expanded_values(v, memo, active)
            if n > MAX_YAML_VALUES:
                break
    active.discard(key)
    memo[key] = n
    if n > MAX_YAML_VALUES:
        raise _TooBig(f"more than {MAX_YAML_VALUES:,} values with its aliases expanded")
    return n


def safe_load_bounded(text: str) -> Any:
    """``yaml.safe_load`` with aliases limited (:data:`MAX_YAML_ALIASES`, :data:`MAX_YAML_VALUES`).

    Raises:
        yaml.YAMLError: not YAML. ValueError: the document is too big (the message says why).
    """
    loader = _BoundedLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except _TooBig as exc:
            raise ValueError(str(exc)) from None
        if node is None:
            return None
        try:
            _expanded_values(node, {}, set())
        except _TooBig as exc:
            raise ValueError(str(exc)) from None
        return loader.construct_document(node)
    finally:
        loader.dispose()


def read_yaml(path, what: str, missing_hint: str = "") -> Any:
    """Parsed content of a YAML file; :class:`ConfigError` naming ``what`` when missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path} not found{missing_hint}")
    return parse_yaml_text(path, what)


def parse_yaml_text(path: Path, what: str) -> Any:
    """``yaml.safe_load`` of a file's text; :class:`ConfigError` when it is not UTF-8 text or not YAML."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_YAML_BYTES:
            raise ConfigError(f"{what} {path}: {size:,} bytes is above the limit of {MAX_YAML_BYTES:,} bytes for a "
                              "YAML file; is it the right file?")
        with open(path, "rb") as f:  # a growing file or a device: never read more than the limit
            raw = f.read(MAX_YAML_BYTES + 1)
        if len(raw) > MAX_YAML_BYTES:
            raise ConfigError(f"{what} {path}: more than {MAX_YAML_BYTES:,} bytes; is it the right file?")
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not UTF-8 text (byte {exc.start}); is it a YAML file?") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror})") from None
    try:
        return safe_load_bounded(text)
    except ValueError as exc:
        raise ConfigError(f"{path}: refusing the YAML file: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid YAML (nested too deeply)") from None
