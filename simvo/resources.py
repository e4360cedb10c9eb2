"""Where simvo's data folders are: ``scenes``, ``flights`` and ``model`` (presets, CI checkpoints).

They sit at the top of the repository. A source checkout (or an editable install) finds them
beside the ``simvo`` package; a wheel installs them under ``<prefix>/share/simvo/`` (see
pyproject's ``data-files``). ``SIMVO_HOME`` overrides both: a folder holding the three.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def data_dir(name: str) -> Path:
    """The folder ``name`` (``"scenes"``, ``"flights"`` or ``"model"``).

    Order: ``$SIMVO_HOME/<name>``, the source tree, ``<sys.prefix>/share/simvo/<name>`` (then the
    base interpreter's prefix). Where none exists the source-tree path is returned, so that the
    caller's "missing file" error names the place a checkout would have it.
    """
    home = os.environ.get("SIMVO_HOME")
    candidates = [Path(home) / name] if home else []
    candidates.append(_SOURCE_ROOT / name)
    candidates += [Path(prefix) / "share" / "simvo" / name for prefix in dict.fromkeys((sys.prefix, sys.base_prefix))]
    for c in candidates:
        if c.is_dir():
            return c
    return _SOURCE_ROOT / name
