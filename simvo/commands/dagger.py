"""``simvo dagger``: closed-loop fine-tuning, DAgger-style (fly the suite on the model, record,
fine-tune on the recordings plus the recipe's data, repeat; keep the best round)."""

from __future__ import annotations

from simvo.commands.argtypes import (PathList, name_list, nonnegative_float, nonnegative_int, output_option, positive_float, positive_int,
                                     probability, resolution_px, seed_list)

#: simvo.jobs.dagger's DEFAULT_HOLDOUT_MISSIONS / _SEEDS (that module imports torch; a test keeps them equal)
DEFAULT_HOLDOUT_MISSIONS = ("low_right_turn", "low_descent")
DEFAULT_HOLDOUT_SEEDS = (100, 101, 102)

NAME = "dagger"
HELP = ("closed-loop fine-tuning (DAgger-style): fly the mission suite on the model, record the flights, "
        "fine-tune on them plus the training data, repeat; prints the suite's success per round, keeps the best")
DESCRIPTION = (
    "Round k flies the mission suite (flights/missions/, or --missions) from the same seeded jittered starts with "
    "model k as the only navigation source (round 0: --checkpoint), records every flight as a Mid-Air trajectory "
    "(true poses: the targets), then fine-tunes model k on --data plus every recording so far into model k+1 "
    "(best validation epoch on --val). After --rounds rounds the last model is flown too. Every model also flies a "
    "held-out suite (--holdout-missions from --holdout-seeds, never recorded or trained on), and the round with the "
    "highest held-out success (ties: lower held-out final true error, then nav drift) is exported to OUT/best.pt: "
    "the kept round is chosen on flights it was not fine-tuned on. OUT/summary.md has the table. "
    "Rerunning the command with the same --out resumes it."
)


def add_arguments(p) -> None:
    p.add_argument("--checkpoint", default=None,
                   help="model of round 0 (default: the shipped model/ci/selfattention_small.pt)")
    p.add_argument("--data", action=PathList, required=True, metavar="ROOT",
                   help="training data root(s) mixed into every round (e.g. the recipe's train splits)")
    p.add_argument("--val", required=True, help="validation data root of the fine-tuning runs")
    output_option(p, "--out", kind="dagger-run", folder=True, default="runs/dagger",
                  help="run folder (rounds, recordings, summary, best.pt): new, empty or a simvo DAgger run (resumed)")
    p.add_argument("--overwrite", action="store_true",
                   help="use an existing --out folder that simvo did not write (never the data)")
    p.add_argument("--rounds", type=positive_int, default=3, help="fine-tuning rounds")
    p.add_argument("--missions", type=name_list, default=None, metavar="NAME,NAME,...",
                   help="comma-separated suite missions flown, recorded and fine-tuned on (default: all but the "
                        "held-out ones)")
    p.add_argument("--seeds", type=seed_list, default="0,1,2", metavar="N,N,...",
                   help="seeds of the jittered starts (every round)")
    p.add_argument("--holdout-missions", type=name_list, default=",".join(DEFAULT_HOLDOUT_MISSIONS),
                   metavar="NAME,NAME,...",
                   help="missions of the held-out suite that chooses the kept round (not in --missions)")
    p.add_argument("--holdout-seeds", type=seed_list, default=",".join(map(str, DEFAULT_HOLDOUT_SEEDS)),
                   metavar="N,N,...", help="seeds of the held-out starts (not in --seeds)")
    p.add_argument("--jitter", type=nonnegative_float, default=0.5,
                   help="true start displaced up to this many metres per axis, unknown to the drone")
    p.add_argument("--resolution", type=resolution_px, default=128, help="onboard camera size in pixels (16..4096)")
    p.add_argument("--epochs", type=positive_int, default=3, help="fine-tuning epochs per round")
    p.add_argument("--lr", type=positive_float, default=1e-4, help="fine-tuning learning rate")
    p.add_argument("--optimizer", choices=("adagrad", "adam"), default="adam",
                   help="adam, unlike train's adagrad: the shipped CI models were trained with Adam, as the paper's "
                        "Adagrad did not learn on these flights (model/ci/README.md)")
    p.add_argument("--batch-size", type=positive_int, default=15, help="segments per batch (as simvo train)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the fine-tuning runs (round k: seed + k)")
    p.add_argument("--loader-workers", type=nonnegative_int, default=0,
                   help="DataLoader worker processes (0, unlike train's 2: the flights and fine-tuning share the cores)")
    p.add_argument("--reverse-prob", type=probability, default=0.25, metavar="P",
                   help="motion augmentation: chance a segment is played backwards")
    p.add_argument("--static-prob", type=probability, default=0.1, metavar="P",
                   help="motion augmentation: chance a segment is one frame repeated")
    p.add_argument("--max-stride", type=positive_int, default=3, metavar="N", help="frame skipping: strides 1..N")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args) -> int:
    from simvo.commands.argtypes import check_threads

    check_threads(args.loader_workers, "--loader-workers")
    from simvo.jobs.dagger import DaggerConfig, run_dagger
    from simvo.resources import data_dir

    checkpoint = args.checkpoint or data_dir("model") / "ci" / "selfattention_small.pt"
    missions = args.missions
    cfg = DaggerConfig(checkpoint=checkpoint, data=tuple(args.data), val=args.val, out=args.out, rounds=args.rounds,
                       missions=missions, seeds=args.seeds, holdout_missions=tuple(args.holdout_missions),
                       holdout_seeds=tuple(args.holdout_seeds), start_jitter_m=args.jitter, resolution_px=args.resolution,
                       epochs=args.epochs, lr=args.lr, optimizer=args.optimizer, batch_size=args.batch_size,
                       seed=args.seed, workers=args.loader_workers, reverse_probability=args.reverse_prob,
                       static_probability=args.static_prob, max_stride=args.max_stride, progress=not args.quiet,
                       overwrite=args.overwrite)
    result = run_dagger(cfg)
    print(f"wrote {cfg.out / 'summary.md'} and {cfg.out / 'summary.json'}")
    return 0 if result.rounds else 1
