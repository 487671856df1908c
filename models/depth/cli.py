"""Command-line parsers of the depth network, for ``uav-oa`` to mount.

:func:`add_depth_commands` adds ``depth`` to the ``train``, ``dataset`` and ``bench`` groups and
``predict``, ``evaluate``, ``walls``, ``ship`` to the ``depth`` group; every parser it adds sets
``depth_main`` (call ``args.depth_main(args)``; it returns the exit code). ``uav-oa``'s entry point
(:func:`uav_oa.cli.main`) runs it and turns the depth package's errors (all ``ValueError`` subclasses) into
one ``uav-oa: error:`` line and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from models.cluster.options import add_ray_arguments, ray_options
from models.depth.errors import DepthCheckpointError
from models.shipped import DEPTH_NAME, shipped_weights

if TYPE_CHECKING:
    _Sub = argparse._SubParsersAction[argparse.ArgumentParser]

RANDOMIZE_PROFILES = ("wide", "fov")
"""The names of :data:`models.depth.randomize.PROFILES` (the parsers import no heavy library)."""


# ---- handlers ----------------------------------------------------------------------------------


def main_dataset(args: argparse.Namespace) -> int:
    """``dataset depth``: export the RGB-D splits (resuming a folder's unfinished export unless ``--fresh``)."""
    from models.depth.export import ExportConfig, default_splits, export_dataset, randomized_splits
    from models.depth.randomize import PROFILES

    if args.randomize:
        splits = randomized_splits(args.train_per_world, args.val_per_world, args.test_per_world)
        out = args.out or Path("runs/depth-data-rand")
    else:
        splits = default_splits(args.train_per_world, args.val_per_world, args.shift_per_world,
                                args.shift_test_per_world, args.test_per_world)
        out = args.out or Path("runs/depth-data")
    cfg = ExportConfig(out_dir=str(out), seed=args.seed, size=args.size, shard_size=args.shard_size,
                       splits=splits, compress=not args.no_compress,
                       randomize=PROFILES[args.randomize] if args.randomize else None)
    t0 = time.perf_counter()
    ray = ray_options(args)
    if ray is None:
        paths = export_dataset(cfg, progress=not args.no_progress, only=args.splits or None, fresh=args.fresh)
    else:
        from models.cluster.depth_tasks import split_runner  # deferred: the ray extra

        with split_runner(ray, progress=not args.no_progress) as runner:
            paths = export_dataset(cfg, progress=not args.no_progress, only=args.splits or None, fresh=args.fresh,
                                   runner=runner)
    splits_summary: dict[str, Any] = {}
    summary = {"out": str(out), "splits": splits_summary, "elapsed_s": round(time.perf_counter() - t0, 1)}
    for name, path in paths.items():
        m = json.loads(path.read_text())
        size = sum((path.parent / s["file"]).stat().st_size for s in m["shards"])
        splits_summary[name] = {"manifest": str(path), "count": m["count"], "bytes": size,
                                   "elapsed_s": m["elapsed_s"]}
    print(json.dumps(summary) if args.json else json.dumps(summary, indent=2))
    return 0


def main_train(args: argparse.Namespace) -> int:
    """``train depth``: train or fine-tune (resumes ``RUN_DIR/last.pt`` unless ``--fresh``)."""
    from models.depth.networks import DiscriminatorConfig, GeneratorConfig
    from models.depth.train import TrainConfig, train

    finetune = args.finetune is not None
    if args.real and not finetune:
        raise ValueError("--real fine-tunes a trained generator: add --finetune (the shipped one) or --finetune CKPT")
    if args.freeze is not None and not finetune:
        raise ValueError("--freeze applies to --finetune only (other training trains every layer)")
    if args.mix_sim and not args.real:
        raise ValueError("--mix-sim mixes simulated pairs into real ones: it needs --finetune --real SOURCE...")
    if args.real_augment and not args.real:
        raise ValueError("--real-augment copies real pairs: it needs --finetune --real SOURCE...")
    if args.real_augment < 0:
        raise ValueError(f"--real-augment must be >= 0, got {args.real_augment}")
    shaped = args.real_augment_zoom or args.real_augment_camera or args.real_augment_crop is not None
    if shaped and not args.real_augment:
        raise ValueError("--real-augment-zoom, --real-augment-camera and --real-augment-crop shape the copies: they "
                         "need --real-augment N")
    crop = TrainConfig.real_augment_crop if args.real_augment_crop is None else args.real_augment_crop
    if not 0.1 <= crop <= 1.0:
        raise ValueError(f"--real-augment-crop takes a fraction in [0.1, 1], got {crop:g}")
    zoom = tuple(args.real_augment_zoom) if args.real_augment_zoom else TrainConfig.real_augment_zoom
    if not 0.0 < zoom[0] <= zoom[1]:
        raise ValueError(f"--real-augment-zoom takes LO HI with 0 < LO <= HI, got {zoom[0]:g} {zoom[1]:g}")
    run_dir = args.run_dir or Path("runs/depth-ft" if finetune else "runs/depth")
    if args.fresh and (run_dir / "last.pt").exists():
        raise DepthCheckpointError(
            f"{run_dir / 'last.pt'} exists; --fresh will not overwrite a run (pick another --run-dir)"
        )
    cfg = TrainConfig(
        data_dir=str(args.data), run_dir=str(run_dir),
        train_split=args.train_split or ("shift_train" if finetune and not args.mix_sim else "train"),
        val_split=args.val_split or ("shift_test" if finetune else "val"),
        batch_size=args.batch, lr=args.lr, lambda_l1=args.lambda_l1, budget_s=args.budget_min * 60.0,
        max_steps=args.max_steps, checkpoint_every_s=args.checkpoint_min * 60.0, threads=args.threads,
        seed=args.seed, finetune_from=str(args.finetune) if finetune else None, train_limit=args.train_limit,
        val_limit=args.val_limit, init_from=str(args.init_from) if args.init_from else None,
        lr_decay_start=args.lr_decay_start, near_weight=args.near_weight, near_depth_m=args.near_depth_m,
        real=tuple(args.real or ()), real_split=args.split, freeze=args.freeze or "encoder",
        mix_sim=args.mix_sim, mix_limit=args.mix_limit, real_augment=args.real_augment,
        real_augment_zoom=zoom, real_augment_camera=args.real_augment_camera, real_augment_crop=crop,
    )  # fmt: skip
    gcfg = GeneratorConfig(input_size=args.input_size, base_filters=args.filters, scaling=args.scaling)
    dcfg = DiscriminatorConfig(base_filters=args.disc_filters)
    res = train(cfg, gcfg, dcfg, progress=not args.no_progress, resume=not args.fresh)
    summary = {"run_dir": str(res.run_dir), "step": res.step, "elapsed_s": round(res.elapsed_s, 1),
               "last": str(res.last), "best": str(res.best) if res.best else None,
               "val": {k: v for k, v in res.val.items() if k != "event"}}
    print(json.dumps(summary) if args.json else json.dumps(summary, indent=2))
    return 0


def main_predict(args: argparse.Namespace) -> int:
    """``depth predict``: coloured (and with ``--metric`` 16-bit mm) depth PNGs of image files."""
    from models.depth.estimator import DepthEstimator
    from models.depth.predict import predict_images
    from models.depth.real.calib import camera_option

    intr = camera_option(args.camera) if args.camera is not None else None  # a bad camera fails before the load
    est = DepthEstimator.load(args.checkpoint, threads=args.threads)
    written = predict_images(args.images, args.out, metric=args.metric, estimator=est, intrinsics=intr)
    if args.json:
        print(json.dumps({"files": [str(p) for p in written]}))
    else:
        for p in written:
            print(p)
    return 0


def main_evaluate(args: argparse.Namespace) -> int:
    """``depth evaluate``: the paper's table and the test-world metrics (Markdown + JSON); with ``--real``, the
    real RGB-D sources only (no simulated data needed)."""
    if args.split is not None and not args.real:
        raise ValueError("--split chooses real pairs: it needs --real SOURCE...")
    if args.real and args.ray is not None:
        raise ValueError("--ray scores the simulated splits; --real runs on this machine")
    if args.real:
        from models.depth.real.evaluate import RealEvalConfig
        from models.depth.real.evaluate import main as real_main

        rcfg = RealEvalConfig(sources=tuple(args.real), checkpoint=str(args.checkpoint) if args.checkpoint else None,
                              out_dir=str(args.out or "runs/depth/real-eval"), threads=args.threads,
                              view=args.real_view, fill=args.real_fill, split=args.split, part=args.part)
        return real_main(rcfg, as_json=args.json)
    from models.depth.evaluate import EvalConfig
    from models.depth.evaluate import main as eval_main

    cfg = EvalConfig(checkpoint=str(args.checkpoint or "runs/depth/best.pt"),
                     finetuned=str(args.finetuned) if args.finetuned else None, data_dir=str(args.data),
                     out_dir=str(args.out or "runs/depth/eval"), limit=args.limit, threads=args.threads)
    return eval_main(cfg, as_json=args.json, ray=ray_options(args))


def main_walls(args: argparse.Namespace) -> int:
    """``depth walls``: on wall-filled views, the error beside the wall's texture and period."""
    from models.depth.walls import main as walls_main

    return walls_main(str(args.checkpoint) if args.checkpoint else None, str(args.data), args.split, str(args.out),
                      args.threads, as_json=args.json, period_factors=tuple(args.period_factors))


def main_compare(args: argparse.Namespace) -> int:
    """``depth compare``: parts 1 and 2 of the shipping rule, a candidate against the shipped generator."""
    from models.depth.compare import main as compare_main

    return compare_main(args.candidate, args.against, args.data, args.split, tuple(args.real or ()),
                        args.real_split, args.part, args.threads, args.json)


def main_ship(args: argparse.Namespace) -> int:
    """``depth ship``: a training checkpoint's generator -> ``models/weights/depth_g.pt`` (fp16)."""
    from models.depth.train import ship_generator

    path = ship_generator(args.checkpoint, args.out, half=not args.fp32)
    print(json.dumps({"written": str(path), "bytes": path.stat().st_size}))
    return 0


def main_bench(args: argparse.Namespace) -> int:
    """``bench depth``: FPS ours vs the paper-size reference, and delta1 on the test worlds."""
    from models.depth.bench import main as bench_main

    return bench_main(str(args.checkpoint) if args.checkpoint else None, args.threads, args.seconds,
                      args.views_per_world, as_json=args.json)


# ---- parsers ------------------------------------------------------------------------------------


def add_dataset_parser(sub: _Sub) -> argparse.ArgumentParser:
    """``dataset depth``."""
    p = sub.add_parser("depth", help="export RGB-D pairs for the depth network (Depth-*, Shift-*, Env-* views); "
                                     "resumes an unfinished export of the same settings")
    p.add_argument("--out", type=Path, default=None,
                   help="root folder (default runs/depth-data; with --randomize runs/depth-data-rand)")
    p.add_argument("--randomize", nargs="?", const="wide", default=None, choices=RANDOMIZE_PROFILES,
                   metavar="PROFILE",
                   help="the randomised split set (train, val, test): materials, lights, camera effects, H.264 and "
                        "the field of view (50-100 deg) drawn per pair, each image mapped into the network's camera "
                        "as a real one is; PROFILE wide (default: all of it) or fov (the field of view only)")
    p.add_argument("--fresh", action="store_true", help="replace existing split folders instead of resuming them")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", type=int, default=128, help="side of the square pairs (default 128)")
    p.add_argument("--splits", nargs="+", default=None,
                   help="only these splits (train val shift_train shift_test test, with --randomize train val test; "
                        "default all)")
    p.add_argument("--train-per-world", type=int, default=1000, help="augmented pairs per Depth-* world")
    p.add_argument("--val-per-world", type=int, default=50, help="held-out views per Depth-* world")
    p.add_argument("--shift-per-world", type=int, default=1000,
                   help="augmented pairs per Shift-* world (not with --randomize)")
    p.add_argument("--shift-test-per-world", type=int, default=150, help="held-out views per Shift-* world")
    p.add_argument("--test-per-world", type=int, default=200, help="views per test world Env-1..6")
    p.add_argument("--shard-size", type=int, default=1000, help="pairs per .npz shard")
    p.add_argument("--no-compress", action="store_true", help="np.savez instead of savez_compressed")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true")
    add_ray_arguments(p, "the worlds' views")
    p.set_defaults(depth_main=main_dataset)
    return p


def add_train_parser(sub: _Sub) -> argparse.ArgumentParser:
    """``train depth``."""
    p = sub.add_parser("depth", help="train (or fine-tune) the pix2pix depth network; resumes RUN_DIR/last.pt")
    p.add_argument("--data", type=Path, default=Path("runs/depth-data"), help="exported dataset root")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="checkpoints, log.jsonl, samples/ (default runs/depth, runs/depth-ft with --finetune)")
    p.add_argument("--budget-min", type=float, default=60.0, help="total training minutes of the run (all sessions)")
    p.add_argument("--max-steps", type=int, default=None, help="stop at this step as well")
    p.add_argument("--checkpoint-min", type=float, default=5.0, help="minutes between checkpoints (default 5)")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--lambda-l1", type=float, default=100.0)
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--finetune", type=Path, nargs="?", const=shipped_weights(DEPTH_NAME), default=None,
                   metavar="CKPT",
                   help="fine-tune CKPT (default: the shipped generator) on shift_train, or with --real on real pairs, "
                        "with the encoder frozen")
    p.add_argument("--freeze", choices=("encoder", "none"), default=None,
                   help="--finetune: freeze the encoder (default: the U-Net's down-sampling path, BatchNorm "
                        "statistics included) or none (every layer trains)")
    p.add_argument("--real", nargs="+", metavar="SOURCE", default=None,
                   help="--finetune on real RGB-D pairs instead of --data: [KIND:]PATH[,KEY=VALUE]... as depth "
                        "evaluate --real takes them; only the training part of --split is read")
    p.add_argument("--split", default="time:0.5",
                   help="--real: which pairs train, never by random frame: time:F (stamped in the first F of each "
                        "recording's time span), order:F (the first F in its list) or recording (all); default "
                        "%(default)s")
    p.add_argument("--mix-sim", type=float, default=0.0, metavar="SHARE",
                   help="--real: draw this share of each batch from --data's --train-split (default train), so the "
                        "network keeps the simulated worlds while it learns the real ones (default 0: real only)")
    p.add_argument("--mix-limit", type=int, default=4000,
                   help="--mix-sim: simulated pairs held in memory, spread over the split (default %(default)s)")
    p.add_argument("--real-augment", type=int, default=0, metavar="N",
                   help="--real: N augmented copies of each training pair beside it and its mirror image: seen "
                        "nearer or farther (focal length and depth scaled alike), moved in the frame, in other "
                        "light (default 0)")
    p.add_argument("--real-augment-zoom", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="--real-augment: the copies are shown s times larger at 1/s times the depth, s log-uniform "
                        "in [LO, HI] (default 0.8 1.25)")
    p.add_argument("--real-augment-camera", action="store_true",
                   help="--real-augment: each copy also through another camera (noise, blur, exposure, white "
                        "balance, vignetting, JPEG), with the simulated randomiser's ranges")
    p.add_argument("--real-augment-crop", type=float, default=None, metavar="F",
                   help="--real-augment: each copy keeps a window of F to 1 times the width and height, at its "
                        "true place in the view (a narrower camera looking the same way; default 1: the whole image)")
    p.add_argument("--init-from", type=Path, default=None,
                   help="start a new run from this checkpoint's weights (a run's .pt or a shipped depth_g.pt)")
    p.add_argument("--lr-decay-start", type=float, default=None,
                   help="fraction of the budget after which the rate falls linearly to 0 (default: constant)")
    p.add_argument("--near-weight", type=float, default=0.0,
                   help="extra L1 weight on pixels nearer than --near-depth-m (default 0: pix2pix's plain L1)")
    p.add_argument("--near-depth-m", type=float, default=1.5, help="near threshold of --near-weight (m)")
    p.add_argument("--train-split", default=None, help="default train (shift_train with --finetune)")
    p.add_argument("--val-split", default=None, help="default val (shift_test with --finetune)")
    p.add_argument("--train-limit", type=int, default=None, help="use only the first N training pairs")
    p.add_argument("--val-limit", type=int, default=300,
                   help="validation pairs scored per checkpoint, evenly spaced over the split")
    p.add_argument("--input-size", type=int, default=128, help="generator input side (new runs only)")
    p.add_argument("--filters", type=int, default=32, help="generator base filters (new runs only)")
    p.add_argument("--disc-filters", type=int, default=32, help="discriminator base filters (new runs only)")
    p.add_argument("--scaling", choices=("log", "linear"), default="log", help="depth output scaling (new runs)")
    p.add_argument("--fresh", action="store_true", help="refuse to resume; fail if RUN_DIR/last.pt exists")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(depth_main=main_train)
    return p


def add_depth_group(sub: _Sub) -> None:
    """``predict``, ``evaluate``, ``walls``, ``compare`` and ``ship`` under the ``depth`` group."""
    pr = sub.add_parser("predict", help="depth PNGs of image files (coloured; --metric adds 16-bit mm)")
    pr.add_argument("images", nargs="+", type=Path, help="image files")
    pr.add_argument("--out", type=Path, required=True, help="output folder")
    pr.add_argument("--metric", action="store_true", help="also OUT/depth_mm/<stem>.png, 16-bit millimetres")
    pr.add_argument("--camera", default=None, metavar="intrinsics=fx,fy,cx,cy|calib=FILE",
                    help="the images' camera, as a real source's option: each image is mapped into the network's "
                         "camera, which keeps the metric scale (default: squashed to the input, right only for a "
                         "90 x 74 deg camera)")
    pr.add_argument("--checkpoint", type=Path, default=None, help="default: models/weights/depth_g.pt")
    pr.add_argument("--threads", type=int, default=None)
    pr.add_argument("--json", action="store_true")
    pr.set_defaults(depth_main=main_predict)
    ev = sub.add_parser("evaluate", help="the paper's depth table + metrics on Env-1..6 (Markdown + JSON)")
    ev.add_argument("--checkpoint", type=Path, default=None,
                    help="default runs/depth/best.pt; with --real the shipped models/weights/depth_g.pt")
    ev.add_argument("--finetuned", type=Path, default=Path("runs/depth-ft/best.pt"))
    ev.add_argument("--data", type=Path, default=Path("runs/depth-data"))
    ev.add_argument("--out", type=Path, default=None, help="default runs/depth/eval (with --real runs/depth/real-eval)")
    ev.add_argument("--real", nargs="+", metavar="SOURCE", default=None,
                    help="score real RGB-D pairs instead: [KIND:]PATH[,KEY=VALUE]..., e.g. "
                         "tum:DIR,scale=1000,intrinsics=615,615,319.5,239.5, pairs:DIR,intrinsics=... or "
                         "bag:FLIGHT.bag (a ROS 1/2 bag with colour, depth and CameraInfo) or nyu:FILE.mat (NYU Depth "
                         "v2's labelled file; the nyu extra); docs/depth.md#real-images")
    ev.add_argument("--real-view", choices=("embed", "squash", "truth"), default="embed",
                    help="--real: map each image into the network's camera with its intrinsics (embed, default), "
                         "squash it to the input as depth predict does, or score the true depth itself through the "
                         "embed mapping at the network's input size (truth: the ceiling that resolution leaves)")
    ev.add_argument("--real-fill", choices=("edge", "black", "grey"), default="edge",
                    help="--real-view embed: what the network's frame shows around the real image (default edge)")
    ev.add_argument("--split", default=None,
                    help="--real: score one part of each source, split as train depth --real splits it: time:F, "
                         "order:F or recording (default: every pair)")
    ev.add_argument("--part", choices=("test", "train"), default="test",
                    help="--split: the held-out part (test, default) or the training part")
    ev.add_argument("--limit", type=int, default=None, help="score only the first N pairs of each split")
    ev.add_argument("--threads", type=int, default=1)
    ev.add_argument("--json", action="store_true")
    add_ray_arguments(ev, "the scoring (a row or a test world per task)")
    ev.set_defaults(depth_main=main_evaluate)
    wa = sub.add_parser("walls", help="wall-filled views: the error against the wall's texture period (md, json, png)")
    wa.add_argument("--checkpoint", type=Path, default=None, help="default: models/weights/depth_g.pt")
    wa.add_argument("--data", type=Path, default=Path("runs/depth-data"), help="dataset root (labelled splits)")
    wa.add_argument("--split", default="test", help="split folder under --data (default test: Env-1..6)")
    wa.add_argument("--out", type=Path, default=Path("runs/depth/walls"))
    wa.add_argument("--period-factors", type=float, nargs="*", default=[0.5, 2.0],
                    help="render each view again with every wall's period times each factor (none: skip)")
    wa.add_argument("--threads", type=int, default=1)
    wa.add_argument("--json", action="store_true")
    wa.set_defaults(depth_main=main_walls)
    co = sub.add_parser("compare", help="the shipping rule's parts 1 and 2: a candidate generator against the shipped "
                                        "one on real pairs and on the simulated test worlds (docs/depth.md)")
    co.add_argument("candidate", type=Path, help="the candidate's checkpoint (a run's .pt or a generator file)")
    co.add_argument("--against", type=Path, default=None, help="default: the shipped models/weights/depth_g.pt")
    co.add_argument("--data", type=Path, default=None, help="dataset root whose --split (default test: Env-1..6) "
                                                            "both generators score view by view")
    co.add_argument("--split", default="test", help="split folder under --data (default test)")
    co.add_argument("--real", nargs="+", metavar="SOURCE", default=None,
                    help="real RGB-D sources as depth evaluate --real takes them (frames the candidate trained on "
                         "are refused: give --real-split and --part test)")
    co.add_argument("--real-split", default=None, help="--real: score one part of each source (time:F, order:F)")
    co.add_argument("--part", choices=("test", "train"), default="test", help="--real-split: which part")
    co.add_argument("--threads", type=int, default=1)
    co.add_argument("--json", action="store_true")
    co.set_defaults(depth_main=main_compare)
    sh = sub.add_parser("ship", help="a training checkpoint's generator -> models/weights/depth_g.pt")
    sh.add_argument("checkpoint", type=Path)
    sh.add_argument("--out", type=Path, default=Path("models/weights/depth_g.pt"))
    sh.add_argument("--fp32", action="store_true", help="keep float32 weights (default float16)")
    sh.set_defaults(depth_main=main_ship)


def add_bench_parser(sub: _Sub) -> argparse.ArgumentParser:
    """``bench depth``."""
    p = sub.add_parser("depth", help="generator FPS vs the paper-size unet_256/64, delta1 on Env-1..6")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: models/weights/depth_g.pt")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seconds", type=float, default=3.0, help="timed seconds per network")
    p.add_argument("--views-per-world", type=int, default=50, help="Env views for delta1 (0: skip)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(depth_main=main_bench)
    return p


def add_depth_commands(train_sub: _Sub | None, dataset_sub: _Sub | None, depth_sub: _Sub | None,
                       bench_sub: _Sub | None) -> None:
    """Mount the depth commands on the main CLI's subparser groups (None skips a group)."""
    if train_sub is not None:
        add_train_parser(train_sub)
    if dataset_sub is not None:
        add_dataset_parser(dataset_sub)
    if depth_sub is not None:
        add_depth_group(depth_sub)
    if bench_sub is not None:
        add_bench_parser(bench_sub)
