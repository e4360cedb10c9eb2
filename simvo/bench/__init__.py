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


#: First line of a benchmarks file simvo began (its marker: ``simvo bench`` updates only such a file).
BENCHMARKS_HEADER = "# Benchmarks\n\nWritten by `simvo bench ...`; each section is one run.\n"
#: Largest benchmarks file read (the repository's is ~60 kB).
MAX_BENCHMARKS_BYTES = 16 << 20


def check_benchmarks_file(path, overwrite: bool = False, what: str = "--out") -> Path:
    """The output policy for ``simvo bench --out``, before the benchmark runs: a new file, or a UTF-8
    Markdown file simvo began (it starts with :data:`BENCHMARKS_HEADER`), whose sections simvo replaces;
    anything else (the user's file, a folder, a binary file) is refused unless ``overwrite`` (then the
    file is started anew). Returns the resolved path.

    Raises:
        ConfigError: one line naming the path and why.
    """
    from simvo.errors import ConfigError
    from simvo.io.output_policy import check_output, probe_writable

    given = str(path)
    check = check_output(path, kind="benchmarks", folder=False, overwrite=True, what=what)  # root, parent, folder
    out = check.path
    probe_writable(out.parent, f"{what} {given}")
    if not out.exists() or overwrite:
        return out
    try:
        if out.stat().st_size > MAX_BENCHMARKS_BYTES:
            raise ConfigError(f"{what} {given} is larger than {MAX_BENCHMARKS_BYTES >> 20} MiB; not a benchmarks file")
        text = out.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {given} is not a text file; refusing to replace it - choose a new --out or pass "
                          "--overwrite") from None
    except OSError as exc:
        raise ConfigError(f"{what} {given}: cannot read it ({exc.strerror})") from None
    if not text.startswith(BENCHMARKS_HEADER.splitlines()[0] + "\n") or "simvo bench" not in text[:200]:
        raise ConfigError(f"{what} {given} exists and simvo did not begin it (it does not start with the "
                          f"'{BENCHMARKS_HEADER.splitlines()[0]}' header simvo writes); refusing to change it - choose "
                          "a new --out or pass --overwrite")
    return out


def write_section(name: str, title: str, body_md: str, path: Path | str = "BENCHMARKS.md",
                  command: str | None = None, overwrite: bool = False) -> Path:
    """Replace (or append) the section ``name`` of BENCHMARKS.md with a dated, machine-stamped body
    (only in a file simvo began, :func:`check_benchmarks_file`; with ``overwrite`` another file is
    started anew)."""
    from simvo.io.atomic import atomic_write_text
    from simvo.io.output_policy import os_errors

    check_benchmarks_file(path, overwrite=overwrite)
    path = Path(path)
    command = command or "simvo " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    section = (f"<!-- bench:{name} -->\n## {title}\n\n- machine: {machine_info()}\n- command: `{command}`\n"
               f"- measured: {stamp}\n\n{body_md.rstrip()}\n<!-- /bench:{name} -->\n")
    fresh = not path.exists() or (overwrite and not path.read_bytes().startswith(BENCHMARKS_HEADER.encode()))
    text = BENCHMARKS_HEADER + "\n" if fresh else path.read_text(encoding="utf-8")
    pattern = re.compile(rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->\n?", re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + "\n\n" + section
    with os_errors(f"--out {path}"):
        return atomic_write_text(path, text)
