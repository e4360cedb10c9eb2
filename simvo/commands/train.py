"""``simvo train``: train SelfAttentionVO or DeepVO on Mid-Air-format or KITTI folders."""

from __future__ import annotations

from simvo.commands.argtypes import (PathList, deprecated_alias, device_option, nonnegative_int, output_option, positive_float, positive_int,
                                     probability)

NAME = "train"
HELP = "train SelfAttentionVO or DeepVO (paper procedure: eq. 3 loss, Adagrad, early stopping), or pretrain FlowNetS on exact flow"
DESCRIPTION = (
    "Train a VO network on segments of 5-7 frames. --data is a folder of Mid-Air climate folders "
    "(as `simvo generate` writes under ./data) or KITTI odometry sequences. Without --val, every 5th "
    "trajectory by name is held out for validation (one trajectory: its last 20% of frames). Writes "
    "RUNDIR/last.pt, best.pt, log.csv and loss_curve.png every epoch. Runs unchanged under torchrun "
    "(DistributedDataParallel, gloo on CPU, NCCL on GPU). "
    "--task flow instead pretrains FlowNetS (the encoder plus FlowNet's refinement decoder, multi-scale EPE loss) "
    "on frame pairs of colour + depth data whose exact optical flow comes from the depth and the ground-truth "
    "poses; it writes RUNDIR/flownets_bn.pth.tar (FlowNetPytorch's layout), which --init takes."
)


def add_arguments(parser) -> None:
    parser.add_argument("--task", choices=("vo", "flow"), default="vo",
                        help="vo: train the VO network; flow: pretrain FlowNetS on simvo's exact optical flow "
                             "(needs depth; the preset gives the input size and widths; Adam; the VO-only options "
                             "--model, --freeze-encoder, --optimizer, --patience are refused or unused; --init takes a FlowNetS "
                             "file, e.g. one trained at another input size)")
    parser.add_argument("--data", action=PathList, default=["data"], metavar="ROOT",
                        help="training data root(s); several are pooled (e.g. a recipe's train split and closed-loop "
                             "recordings from `simvo fly --record`) (default: data)")
    parser.add_argument("--val", default=None, help="validation data root; unset: split off --data")
    parser.add_argument("--model", choices=("selfattention", "deepvo"), default="selfattention")
    parser.add_argument("--preset", default="small", help="model preset: paper, small, or a YAML file")
    parser.add_argument("--epochs", type=positive_int, default=None, help="maximum epochs (default 100; flow: 20)")
    output_option(parser, "--out", kind="train-run", folder=True, default="runs/train",
                  help="run folder (checkpoints, log, plots): new, empty or a simvo run folder")
    parser.add_argument("--overwrite", action="store_true",
                        help="use an existing --out / --cache-dir folder that simvo did not write (never the data)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from last.pt")
    parser.add_argument("--init", default=None,
                        help="initial weights: a simvo checkpoint, FlowNetS (flownets_bn_EPE2.459.pth.tar), "
                             "a DeepVO-pytorch or SelfAttentionVO state dict")
    parser.add_argument("--freeze-encoder", action="store_true", help="do not train the FlowNetS encoder")
    parser.add_argument("--seed", type=nonnegative_int, default=0)
    parser.add_argument("--batch-size", type=positive_int, default=None,
                        help="segments per (global) batch (default 15; flow: 16 pairs per batch)")
    parser.add_argument("--lr", type=positive_float, default=None,
                        help="learning rate (default 0.0005; flow: 0.001; at most 1: MAX_LR in simvo/training/trainer.py)")
    parser.add_argument("--pairs-per-epoch", type=positive_int, default=None, metavar="N",
                        help="flow: train on N randomly drawn pairs per epoch (default: every pair)")
    parser.add_argument("--optimizer", choices=("adagrad", "adam"), default="adagrad",
                        help="adagrad: the paper's; adam: a deviation for experiments")
    parser.add_argument("--patience", type=positive_int, default=15, help="early stopping: epochs without improvement")
    parser.add_argument("--loader-workers", type=nonnegative_int, default=2, help="DataLoader worker processes")
    deprecated_alias(parser, "--workers", "--loader-workers", dest="loader_workers", type=nonnegative_int)
    output_option(parser, "--cache-dir", kind="frame-cache", folder=True, default=None,
                  help="resized-frame cache, may be shared by runs (default: RUNDIR/cache)")
    parser.add_argument("--no-augment", action="store_true",
                        help="train without the photometric augmentation (brightness, contrast, saturation, holes)")
    # the suggested values are simvo.data.motion_augment's SUGGESTED_* (not imported here: it pulls in torch)
    parser.add_argument("--motion-augment", action="store_true",
                        help="motion augmentation with the suggested probabilities: time reversal 0.25, static "
                             "segments 0.1, frame skipping with strides 1-3 (each settable below)")
    parser.add_argument("--reverse-prob", type=probability, default=None, metavar="P",
                        help="chance a training segment is played backwards, targets inverted (default 0, or 0.25 "
                             "with --motion-augment)")
    parser.add_argument("--static-prob", type=probability, default=None, metavar="P",
                        help="chance a training segment is one frame repeated, identity targets (default 0, or 0.1 "
                             "with --motion-augment)")
    parser.add_argument("--max-stride", type=positive_int, default=None, metavar="N",
                        help="frame skipping: each segment takes every s-th frame, s uniform in 1..N, targets "
                             "composed (default 1 = off, or 3 with --motion-augment)")
    # the choices are simvo.data.ground_heights.TRANSLATION_TARGETS (not imported here: it pulls in numpy's users)
    parser.add_argument("--translation-target", choices=("metric", "ground-height"), default="metric",
                        help="what the VO's translation means: metric (metres, the paper's) or ground-height (over the "
                             "earlier frame's height above the ground, times 4 m: what the pixels determine; the "
                             "flights need depth; the flight stack scales it by its own height over a level map) "
                             "(default: metric)")
    device_option(parser, help="torch device of --task vo (flow trains on the CPU; under torchrun each process takes GPU "
                                "LOCAL_RANK: give cuda, not cuda:N)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    deprecated_alias(parser, "--no-progress", "--quiet", dest="quiet", flag=True)


def _motion_options(args) -> dict:
    from simvo.data.motion_augment import MotionAugmentConfig

    base = MotionAugmentConfig.suggested() if args.motion_augment else MotionAugmentConfig()
    return {"reverse_probability": base.reverse_probability if args.reverse_prob is None else args.reverse_prob,
            "static_probability": base.static_probability if args.static_prob is None else args.static_prob,
            "max_stride": base.max_stride if args.max_stride is None else args.max_stride}


def _run_flow(args) -> int:
    from simvo.errors import ConfigError
    from simvo.training.flow_trainer import FlowTrainConfig, train_flow

    vo_only = [flag for flag, given in (("--freeze-encoder", args.freeze_encoder),
                                        ("--model deepvo", args.model != "selfattention"),
                                        ("--translation-target", args.translation_target != "metric")) if given]
    if vo_only:
        raise ConfigError(f"--task flow trains the whole FlowNetS; {', '.join(vo_only)} only apply to --task vo")
    reverse = 0.5 if args.reverse_prob is None else args.reverse_prob
    static = 0.05 if args.static_prob is None else args.static_prob
    cfg = FlowTrainConfig(data=args.data, val=args.val, preset=args.preset, epochs=args.epochs or 20, out=args.out,
                          resume=args.resume, seed=args.seed, batch_size=args.batch_size or 16, lr=args.lr or 0.001,
                          augment=not args.no_augment, max_stride=args.max_stride or 3, reverse_probability=reverse,
                          static_probability=static, max_pairs_per_epoch=args.pairs_per_epoch,
                          workers=args.loader_workers, cache_dir=args.cache_dir, progress=not args.quiet,
                          init=args.init, overwrite=args.overwrite)
    result = train_flow(cfg)
    print(f"{result.epochs_completed} epochs: best validation EPE {result.best_val_epe:.4f} px (epoch {result.best_epoch})"
          f" -> {result.run_dir / 'flownets_bn.pth.tar'}")
    return 0


def run(args) -> int:
    from simvo.commands.argtypes import check_threads
    from simvo.training.trainer import TrainConfig, train

    check_threads(args.loader_workers, "--loader-workers")
    if args.device.startswith("cuda:"):
        from simvo.errors import ConfigError

        raise ConfigError(f"--device {args.device}: train takes GPU LOCAL_RANK (0 without torchrun); give --device "
                          "cuda and pick the GPU with CUDA_VISIBLE_DEVICES")
    if args.task == "flow":
        return _run_flow(args)
    if args.pairs_per_epoch is not None:
        from simvo.errors import ConfigError

        raise ConfigError("--pairs-per-epoch applies to --task flow only")
    cfg = TrainConfig(data=args.data, val=args.val, model=args.model, preset=args.preset, epochs=args.epochs or 100,
                      out=args.out, resume=args.resume, init=args.init, freeze_encoder=args.freeze_encoder,
                      seed=args.seed, batch_size=args.batch_size or 15, lr=args.lr or 0.0005, optimizer=args.optimizer,
                      patience=args.patience,
                      workers=args.loader_workers, cache_dir=args.cache_dir, augment=not args.no_augment,
                      device=args.device, progress=not args.quiet, overwrite=args.overwrite,
                      translation_target=args.translation_target, **_motion_options(args))
    result = train(cfg)
    if int(__import__("os").environ.get("RANK", "0")) == 0:
        how = "stopped early" if result.stopped_early else "finished"
        print(f"{how} after {result.epochs_completed} epochs: best validation loss {result.best_val_loss:.5g} "
              f"(epoch {result.best_epoch}) -> {result.run_dir / 'best.pt'}")
    return 0
