"""``simvo study``: epochs to the best validation loss per model over several seeds (the paper's claim)."""

from __future__ import annotations

from simvo.commands.argtypes import (check_threads, deprecated_alias, lengths_m, name_list, nonnegative_int, output_option,
                                     positive_float, positive_int, seed_list)

NAME = "study"
#: Output-policy kind of a study folder.
STUDY_KIND = "study"
HELP = "train each model with several seeds to early stopping; table epochs-to-best and test metrics"
DESCRIPTION = (
    "The paper's training claim (SelfAttentionVO converges in fewer epochs than DeepVO), measured: one "
    "`simvo train` run per model and seed in OUT/<model>_s<seed> (finished runs skipped, unfinished ones "
    "resumed), then every best.pt evaluated on --test beside the zero-motion baseline. Writes "
    "OUT/study.md, study.json and study_loss.png. --summary-only skips training."
)


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="training data root (Mid-Air format or KITTI)")
    parser.add_argument("--val", required=True, help="validation data root (the early-stopping signal)")
    parser.add_argument("--test", default=None, help="test data root for t_rel / r_rel / ATE (unset: none)")
    output_option(parser, "--out", kind=STUDY_KIND, folder=True, default="runs/study",
                  help="study folder: new, empty or a simvo study (finished runs are kept, unfinished ones resumed)")
    parser.add_argument("--overwrite", action="store_true",
                        help="use an existing --out folder that simvo did not write (never the data)")
    parser.add_argument("--models", type=name_list, default="selfattention,deepvo", metavar="NAME,NAME,...",
                        help="comma-separated model kinds (selfattention, deepvo)")
    parser.add_argument("--seeds", type=seed_list, default="0,1,2", metavar="N,N,...", help="comma-separated training seeds")
    parser.add_argument("--preset", default="small", help="model preset: paper, small, or a YAML file")
    parser.add_argument("--epochs", type=positive_int, default=100, help="epoch cap per run")
    parser.add_argument("--patience", type=positive_int, default=15, help="early stopping (the paper: 15)")
    parser.add_argument("--lengths", type=lengths_m, default="5,10,15,20,25", metavar="M,M,...",
                        help="KITTI drift segment lengths in metres for the test metrics; shorter than the devkit's "
                             "100..800 that evaluate and metrics use, since a study's test flights are tens of metres")
    parser.add_argument("--optimizer", choices=("adagrad", "adam"), default="adagrad",
                        help="adagrad: the paper's (as simvo train); adam: a stated deviation")
    parser.add_argument("--lr", type=positive_float, default=0.0005, help="learning rate (the paper: Adagrad 0.0005)")
    parser.add_argument("--jobs", type=positive_int, default=1, help="runs at a time (each gets cores / jobs threads)")
    parser.add_argument("--loader-workers", type=nonnegative_int, default=0,
                        help="DataLoader worker processes per run (0, unlike train's 2: --jobs runs share the cores)")
    deprecated_alias(parser, "--workers", "--loader-workers", dest="loader_workers", type=nonnegative_int)
    parser.add_argument("--summary-only", action="store_true", help="do not train; summarise the runs there are")


def run(args) -> int:
    from simvo.io.output_policy import check_output, claim_folder, os_errors
    from simvo.jobs.study import StudyConfig, run_study, summarize_study

    cfg = StudyConfig(data=args.data, val=args.val, test=args.test, out=args.out, models=args.models,
                      seeds=args.seeds, preset=args.preset, epochs=args.epochs, patience=args.patience,
                      lengths_m=args.lengths, jobs=args.jobs, extra_train_args=("--loader-workers", str(args.loader_workers), "--optimizer", args.optimizer,
                                                          "--lr", repr(args.lr)))
    check_threads(args.jobs, "--jobs")
    check_threads(args.loader_workers, "--loader-workers")
    preset = args.preset if str(args.preset).endswith((".yaml", ".yml")) else None
    check = check_output(cfg.out, kind=STUDY_KIND, folder=True, inputs=[cfg.data, cfg.val, cfg.test, preset],
                         overwrite=args.overwrite or _legacy_study(cfg))
    if check.note and args.overwrite:
        print(check.note)
    runs = [cfg.run_dir(m, s).name for m in cfg.models for s in cfg.seeds]
    with os_errors(f"--out {cfg.out}"):
        claim_folder(cfg.out, STUDY_KIND, files=("study.json", "study.md", "study_loss.png", *(f"{r}.log" for r in runs)),
                     trees=("eval", *runs))
    if not args.summary_only:
        run_study(cfg)
    summarize_study(cfg)
    print(f"wrote {cfg.out}/study.md, study.json and study_loss.png")
    return 0


def _legacy_study(cfg) -> bool:
    """A study folder of simvo before the marker: it holds only run folders with a training log and
    the study's own files (nothing else is taken for one)."""
    if not cfg.out.is_dir() or (cfg.out / ".simvo-output.json").exists():
        return False
    entries = list(cfg.out.iterdir())
    own = {"study.json", "study.md", "study_loss.png", "eval"}
    runs = [e for e in entries if e.is_dir() and (e / "log.csv").is_file()]
    return bool(runs) and all(e.name in own or e in runs or (e.suffix == ".log" and e.with_suffix("") in runs)
                              for e in entries)
