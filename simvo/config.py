"""Reading YAML config files (flight specs, missions, recipes, model presets) with one clear error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from simvo.errors import ConfigError


def read_yaml(path, what: str, missing_hint: str = "") -> Any:
    """Parsed content of a YAML file; :class:`ConfigError` naming ``what`` when missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path} not found{missing_hint}")
    return parse_yaml_text(path, what)


def parse_yaml_text(path: Path, what: str) -> Any:
    """``yaml.safe_load`` of a file's text; :class:`ConfigError` when it is not UTF-8 text or not YAML."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not UTF-8 text (byte {exc.start}); is it a YAML file?") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid YAML (nested too deeply)") from None
