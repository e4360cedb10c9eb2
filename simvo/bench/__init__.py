"""Benchmarks behind ``simvo bench``: each writes one section of BENCHMARKS.md.

A section holds the machine, the exact command and a table of figures measured side by side in
one run. Sections are delimited by HTML comments so that re-running one benchmark replaces its
own section and keeps the others.

Layer 5 of the package (README "Layout"): imports only its own layer and layers 0-4;
`tests/test_layers.py` checks it.
"""

from __future__ import annotations

import os
import platform
import re
import shlex
import sys
from datetime import datetime, timezone
from pathlib import Path


def machine_info() -> str:
    """One line describing this machine: CPU model, cores, memory, Python, key library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gib = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_gib = int(line.split()[1]) / 2**20
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    libs = []
    for mod in ("numpy", "torch", "mujoco", "cv2"):
        try:
            libs.append(f"{mod} {__import__(mod).__version__}")
        except Exception:
            pass
    mem = f", {mem_gib:.0f} GiB" if mem_gib else ""
    return f"{cpu}, {cores} cores{mem}, Python {platform.python_version()}, {', '.join(libs)}"


def markdown_table(rows: list[dict], columns: list[str] | None = None) -> str:
    """A GitHub-markdown table of dict rows (floats to 3 significant decimals)."""
    if not rows:
        return "_no rows_\n"
    columns = columns or list(rows[0])

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(out) + "\n"


def write_section(name: str, title: str, body_md: str, path: Path | str = "BENCHMARKS.md",
                  command: str | None = None) -> Path:
    """Replace (or append) the section ``name`` of BENCHMARKS.md with a dated, machine-stamped body."""
    from simvo.io.atomic import atomic_write_text

    path = Path(path)
    command = command or "simvo " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    section = (f"<!-- bench:{name} -->\n## {title}\n\n- machine: {machine_info()}\n- command: `{command}`\n"
               f"- measured: {stamp}\n\n{body_md.rstrip()}\n<!-- /bench:{name} -->\n")
    text = path.read_text() if path.exists() else "# Benchmarks\n\nWritten by `simvo bench ...`; each section is one run.\n\n"
    pattern = re.compile(rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->\n?", re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + "\n\n" + section
    return atomic_write_text(path, text)
