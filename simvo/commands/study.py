"""``simvo study``: epochs to the best validation loss per model over several seeds (the paper's claim)."""

from __future__ import annotations

from simvo.commands.argtypes import deprecated_alias, lengths_m, nonnegative_int, positive_float, positive_int

NAME = "study"
HELP = "train each model with several seeds to early stopping; table epochs-to-best and test metrics"
DESCRIPTION = (
    "The paper's training claim (SelfAttentionVO converges in fewer epochs than DeepVO), measured: one "
    "`simvo train` run per model and seed in OUT/<model>_s<seed> (finished runs skipped, unfinished ones "
    "resumed), then every best.pt evaluated on --test beside the zero-motion baseline. Writes "
    "OUT/study.md, study.json and study_loss.png. --summary-only skips training."
)


def _csv(kind):
    def parse(text: str):
        import argparse

        try:
            return tuple(kind(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated values, got {text!r}") from None
    return parse


def add_arguments(parser) -> None:
    parser.add_argument("--data", required=True, help="training data root (Mid-Air format or KITTI)")
    parser.add_argument("--val", required=True, help="validation data root (the early-stopping signal)")
    parser.add_argument("--test", default=None, help="test data root for t_rel / r_rel / ATE (unset: none)")
    parser.add_argument("--out", default="runs/study", help="study folder")
    parser.add_argument("--models", type=_csv(str), default=("selfattention", "deepvo"), help="comma-separated")
    parser.add_argument("--seeds", type=_csv(int), default=(0, 1, 2), help="comma-separated training seeds")
    parser.add_argument("--preset", default="small", help="model preset: paper, small, or a YAML file")
    parser.add_argument("--epochs", type=positive_int, default=100, help="epoch cap per run")
    parser.add_argument("--patience", type=positive_int, default=15, help="early stopping (the paper: 15)")
    parser.add_argument("--lengths", type=lengths_m, default=(5.0, 10.0, 15.0, 20.0, 25.0),
                        help="KITTI drift segment lengths in metres for the test metrics")
    parser.add_argument("--optimizer", choices=("adagrad", "adam"), default="adagrad",
                        help="adagrad: the paper's; adam: a stated deviation")
    parser.add_argument("--lr", type=positive_float, default=0.0005, help="learning rate (the paper: Adagrad 0.0005)")
    parser.add_argument("--jobs", type=positive_int, default=1, help="runs at a time (each gets cores / jobs threads)")
    parser.add_argument("--loader-workers", type=nonnegative_int, default=0, help="DataLoader worker processes per run")
    deprecated_alias(parser, "--workers", "--loader-workers", dest="loader_workers", type=nonnegative_int)
    parser.add_argument("--summary-only", action="store_true", help="do not train; summarise the runs there are")


def run(args) -> int:
    from simvo.jobs.study import StudyConfig, run_study, summarize_study

    cfg = StudyConfig(data=args.data, val=args.val, test=args.test, out=args.out, models=args.models,
                      seeds=args.seeds, preset=args.preset, epochs=args.epochs, patience=args.patience,
                      lengths_m=args.lengths, jobs=args.jobs, extra_train_args=("--loader-workers", str(args.loader_workers), "--optimizer", args.optimizer,
                                                          "--lr", repr(args.lr)))
    if not args.summary_only:
        run_study(cfg)
    summarize_study(cfg)
    print(f"wrote {cfg.out}/study.md, study.json and study_loss.png")
    return 0
