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
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
