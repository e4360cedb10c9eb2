"""FlowNetS pretrained on simvo's exact flow against OpenCV's DIS and Farneback and zero flow: EPE per bin.

End-point error (pixels of the input image, mean over the valid pixels: surfaces visible in both
frames) on the held-out pairs of `--data` (every 2nd consecutive pair of each trajectory with depth;
`--quick`: at most 200 pairs), binned by the true flow's magnitude, at the CI input size (64 px,
preset `small_64px`) and at 128 px (preset `small`). The truth is simvo's exact flow from range depth
and the ground-truth poses (`simvo/data/flow_pairs.py`). Times: one thread, per pair.
"""

from __future__ import annotations

from pathlib import Path

from simvo.errors import ConfigError
from simvo.jobs.flow_eval import evaluate_flow_methods, flow_rows

DEFAULT_DATA = Path("data/ci_v2/test")
DEFAULT_CHECKPOINTS = (Path("runs/flow64/flownets_bn.pth.tar"), Path("runs/flow128/flownets_bn.pth.tar"))
_last_doc: dict = {}


def bench_flow(quick: bool = False, data=None, checkpoint=None) -> list[dict]:
    """Rows of the flow comparison (module docstring). ``checkpoint``: one FlowNetS file or a list (default: those
    of :data:`DEFAULT_CHECKPOINTS` that exist)."""
    data = Path(data) if data is not None else DEFAULT_DATA
    if checkpoint is None:
        paths = [p for p in DEFAULT_CHECKPOINTS if p.is_file()]
    else:
        paths = [Path(p) for p in ([checkpoint] if isinstance(checkpoint, (str, Path)) else checkpoint)]
    missing = [str(p) for p in paths if not p.is_file()]
    if not paths or missing:
        raise ConfigError(f"no FlowNetS checkpoint at {', '.join(missing) or ', '.join(map(str, DEFAULT_CHECKPOINTS))} "
                          "(train one with `simvo train --task flow`, or give --checkpoint)")
    doc = evaluate_flow_methods(data, paths, sizes_px=(64, 128), pair_stride=2,
                                max_pairs=200 if quick else None, progress=lambda s: print(s, flush=True))
    _last_doc.clear()
    _last_doc.update(doc)
    return flow_rows(doc)


def preamble() -> str:
    return ""


def summarize(rows: list[dict]) -> str:
    """Which method has the lowest EPE at each size, and FlowNetS's EPE against the best DIS preset's."""
    lines = [f"Held-out pairs: {_last_doc.get('num_pairs', '?')} per size from `{_last_doc.get('root', '?')}`, "
             f"FlowNetS from {', '.join(f'`{c}`' for c in _last_doc.get('checkpoint', []))}."]
    for size in sorted({r["input px"] for r in rows}):
        at = [r for r in rows if r["input px"] == size]
        best = min(at, key=lambda r: r["EPE all"])
        dis = min((r for r in at if r["method"].startswith("DIS")), key=lambda r: r["EPE all"])
        ours = [r for r in at if r["method"].startswith("FlowNetS")]
        line = f"- {size} px: lowest EPE {best['EPE all']:.3f} px ({best['method']}); best DIS {dis['EPE all']:.3f} px ({dis['method']})"
        if ours:
            o = min(ours, key=lambda r: r["EPE all"])
            verdict = "at or below" if o["EPE all"] <= dis["EPE all"] else "above"
            line += f"; FlowNetS {o['EPE all']:.3f} px ({o['method']}): {verdict} DIS"
        lines.append(line)
    return "\n".join(lines) + "\n"
