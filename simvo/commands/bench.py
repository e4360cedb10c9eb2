"""``simvo bench WHAT``: run a benchmark and write its section of BENCHMARKS.md."""

from __future__ import annotations

NAME = "bench"
HELP = "run a benchmark (render, train, evaluate, stream, env, flow) and update BENCHMARKS.md"

#: what -> (module under simvo.bench, function, section title)
BENCHES = {
    "render": ("render", "bench_render", "Rendering: frames written per second, simvo vs PyBullet TinyRenderer"),
    "train": ("train", "bench_train", "Training: segments per second, peak memory, forward time"),
    "evaluate": ("evaluate", "bench_evaluate", "Evaluation: time per 1,000 frames"),
    "stream": ("stream", "bench_stream", "Streaming: frames per second, recompute-every-window vs cached engine"),
    "env": ("env", "bench_env", "Closed loop: env steps per second and real-time factor"),
    "flow": ("flow", "bench_flow", "Optical flow: FlowNetS pretrained on exact flow vs DIS, Farneback, zero flow (EPE per bin)"),
}


def add_arguments(p) -> None:
    from simvo.commands.argtypes import PathList, output_option

    p.add_argument("what", choices=sorted(BENCHES), help="which benchmark")
    output_option(p, "--out", kind="benchmarks", folder=False, policy="sections", default="BENCHMARKS.md",
                  help="the markdown file to update (a new file or one simvo bench began)")
    p.add_argument("--overwrite", action="store_true",
                   help="start --out anew when it is a file simvo did not begin")
    p.add_argument("--quick", action="store_true", help="fewer frames/iterations (a smoke run; figures are noisier)")
    p.add_argument("--data", default=None, help="flow: held-out colour + depth data (default data/ci_v2/test)")
    p.add_argument("--checkpoint", action=PathList, default=None, metavar="CKPT",
                   help="flow: FlowNetS file(s) (default runs/flow64/ and runs/flow128/flownets_bn.pth.tar)")


def run(args) -> int:
    import importlib

    from simvo.bench import markdown_table, write_section
    from simvo.errors import ConfigError

    from simvo.bench import check_benchmarks_file

    check_benchmarks_file(args.out, overwrite=args.overwrite)  # before the benchmark runs
    mod_name, fn_name, title = BENCHES[args.what]
    try:
        mod = importlib.import_module(f"simvo.bench.{mod_name}")
    except ModuleNotFoundError as exc:
        raise ConfigError(f"benchmark '{args.what}' is not available in this build ({exc.name})") from None
    fn = getattr(mod, fn_name)
    extra = {k: getattr(args, k) for k in ("data", "checkpoint") if getattr(args, k, None) is not None}
    if extra and not set(extra) <= set(fn.__code__.co_varnames):
        raise ConfigError(f"--{'/--'.join(extra)} apply to `simvo bench flow` only")
    kwargs = {k: v for k, v in extra.items() if k in fn.__code__.co_varnames}
    rows = fn(quick=args.quick, **kwargs) if "quick" in fn.__code__.co_varnames else fn(**kwargs)
    notes = getattr(mod, "__doc__", "") or ""
    preamble = getattr(mod, "preamble", None)  # lines under the machine line, e.g. CPU flags
    body = (preamble() + "\n" if preamble is not None else "") + markdown_table(rows)
    summary = getattr(mod, "summarize", None)
    if summary is not None:
        body += "\n" + summary(rows)
    body += "\n" + "\n".join(f"> {line}" if line else ">" for line in notes.strip().splitlines()) + "\n"
    path = write_section(args.what, title, body, path=args.out, overwrite=args.overwrite)
    print(body)
    print(f"updated {path}")
    return 0
