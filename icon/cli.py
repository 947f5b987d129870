"""The ``icon`` command: run single stages by hand, inspect inputs, run the workflow.

Examples::

    icon subjects resources/demo/input
    icon frames input/alice.mp4 out/alice/frames --fps 5 --max-frames 20
    icon segment out/alice/frames out/alice/segment --size 512
    icon check-config config/config.yaml
    icon animate --avatar results/alice/avatar --motion results/bob
    icon run --dry-run            # snakemake with the default profile

Errors in the user's input (unreadable video, bad config, missing input folder) print
one line to stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

EXIT_USER_ERROR = 2
DEFAULT_CONFIG = Path("config/config.yaml")
DEFAULT_PROFILE = Path("profiles/default")
DEMO_VIDEO_NAME = "demo.mp4"
RUN_COMMAND = "run"


class MissingComponentError(RuntimeError):
    """A sub-command needs a part of the package that is not installed."""


def _import(module: str, name: str) -> Any:
    """``from module import name``, imported only when the sub-command runs."""
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise MissingComponentError(f"{module}.{name} is not available ({exc})") from exc


def _user_message(exc: BaseException) -> str | None:
    """The one-line report of an error in the user's input (:func:`icon.errors.user_message`,
    plus a missing file or component), or None for a bug."""
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    from icon.errors import user_message

    if isinstance(exc, (FileNotFoundError, MissingComponentError)):
        return str(exc)
    return user_message(exc)


def _cmd_frames(args: argparse.Namespace) -> int:
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    from icon.stages.frames import extract_frames

    records = extract_frames(args.source, args.out_dir, stride=args.stride, fps=args.fps,
                             max_frames=args.max_frames, max_side=args.max_side)
    print(f"{len(records)} frames written to {args.out_dir}")
    return 0


def _cmd_segment(args: argparse.Namespace) -> int:
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    from icon.stages.segment import segment_frames

    index = segment_frames(args.frames_dir, args.out_dir, size=args.size, margin=args.margin,
                           threshold=args.threshold, min_area=args.min_area)
    print(f"kept {index['n_kept']} of {index['n_frames']} frames; crops in {args.out_dir}")
    return 0


def _cmd_subjects(args: argparse.Namespace) -> int:
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    from icon.stages.inputs import discover_subjects

    for subject in discover_subjects(args.input_dir).values():
        print(f"{subject.name}\t{subject.kind}\t{subject.path}")
    return 0


def _cmd_check_config(args: argparse.Namespace) -> int:
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    import yaml

    from icon.config import load_config

    cfg = load_config(args.config)
    print(f"# {args.config}: valid; with defaults filled:")
    print(yaml.safe_dump(cfg, sort_keys=False), end="")
    return 0


def find_snakefile(cwd: Path | None = None) -> Path:
    """The workflow's Snakefile: ``./Snakefile`` if present, else the checkout's."""
    local = (cwd or Path.cwd()) / "Snakefile"
    if local.is_file():
        return local
    packaged = Path(__file__).resolve().parent.parent / "Snakefile"
    if packaged.is_file():
        return packaged
    raise FileNotFoundError("no Snakefile in the current folder or beside the icon package; "
                            "run `icon run` from the project checkout")


def _cmd_run(args: argparse.Namespace) -> int:
    snakefile = find_snakefile()
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(snakefile)]
    profile = snakefile.parent / DEFAULT_PROFILE
    if profile.is_dir():
        command += ["--workflow-profile", str(profile)]
    return subprocess.call(command + list(args.snakemake_args))


def _cmd_setup_cache(args: argparse.Namespace) -> int:
    setup_cache = _import("icon.body", "setup_cache")
    result = setup_cache()
    if result is not None:
        print(result)
    _import("icon.render.raster", "compile_kernels")()  # before parallel jobs need it
    return 0


def _cmd_train_implicit(args: argparse.Namespace) -> int:
    train_settings = _import("icon.implicit.train", "TrainSettings")
    train = _import("icon.implicit.train", "train_implicit")
    settings = train_settings(steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                              seed=args.seed, use_body_normal=not args.no_body_normal,
                              silhouette=not args.no_silhouette, view_stride=args.view_stride,
                              domain_samples=args.domain_samples)
    path = train(args.train, args.val, args.out_dir, settings)
    print(path)
    return 0


def _cmd_train_normals(args: argparse.Namespace) -> int:
    train_settings = _import("icon.normals.train", "TrainSettings")
    train = _import("icon.normals.train", "train_normals")
    settings = train_settings(steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                              seed=args.seed, noprior=not args.no_ablation,
                              l1_control_steps=args.l1_control_steps, precision=args.precision)
    row = train(args.train, args.val, args.out_dir, settings)
    print(json.dumps({k: v for k, v in row.items() if k.endswith("_deg")}))
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    # lazy: each subcommand loads only what it runs (a fast `icon --help`)
    from icon.stages.animate import MOTION_GLB, MOTION_MP4, animate_avatar, default_out_dir

    out_dir = args.out or default_out_dir(args.avatar, args.motion)
    options = {"fps": args.fps, "smooth_sigma": args.smooth, "resolution": args.resolution,
               "size": args.size}  # unset: the stage's defaults
    record = animate_avatar(args.avatar, args.motion, out_dir,
                            {k: v for k, v in options.items() if v is not None})
    print(f"{len(record['frames'])} frames at {record['fps']:g} fps: "
          f"{Path(out_dir) / MOTION_MP4}, {Path(out_dir) / MOTION_GLB}")
    return 0


def _cmd_demo_input(args: argparse.Namespace) -> int:
    make_demo_video = _import("icon.stages.demo", "make_demo_video")
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    options = {"n_frames": args.frames, "size": args.size}  # unset: the function's defaults
    path = make_demo_video(out_dir / DEMO_VIDEO_NAME,
                           **{k: v for k, v in options.items() if v is not None})
    print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``icon`` command (one sub-command per action)."""
    parser = argparse.ArgumentParser(prog="icon", description=__doc__.split("\n\n")[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help: str
            ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(func=func)
        return p

    p = add("frames", _cmd_frames, "decode a video / image folder / image into frames")
    p.add_argument("source", type=Path, help="video file, folder of images or image")
    p.add_argument("out_dir", type=Path, help="output folder (frame PNGs + frames.json)")
    p.add_argument("--stride", type=int, default=1, help="keep every N-th frame")
    p.add_argument("--fps", type=float, default=None, help="subsample videos to ~this rate")
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--max-side", type=int, default=None, help="downscale longer side to N px")

    p = add("segment", _cmd_segment, "segment the person and write square RGBA crops")
    p.add_argument("frames_dir", type=Path, help="output folder of `icon frames`")
    p.add_argument("out_dir", type=Path, help="output folder (crops + index.json)")
    p.add_argument("--size", type=int, default=512, help="crop side in pixels")
    p.add_argument("--margin", type=float, default=0.1, help="bbox margin per side")
    p.add_argument("--threshold", type=float, default=0.5, help="mask probability threshold")
    p.add_argument("--min-area", type=float, default=0.005, help="min mask area fraction")

    p = add("subjects", _cmd_subjects, "list the subjects of an input folder")
    p.add_argument("input_dir", type=Path)

    p = add("check-config", _cmd_check_config, "validate a workflow config file")
    p.add_argument("config", type=Path, nargs="?", default=DEFAULT_CONFIG)

    p = add(RUN_COMMAND, _cmd_run, "run the Snakemake workflow (default profile)")
    p.add_argument("snakemake_args", nargs=argparse.REMAINDER,
                   help="arguments passed on to snakemake (e.g. --dry-run)")

    add("setup-cache", _cmd_setup_cache,
        "build the body-model cache and compile the rasteriser once")

    p = add("train-implicit", _cmd_train_implicit,
            "train (or resume) the implicit function on synth shards")
    p.add_argument("--train", type=Path, nargs="+", required=True, help="training shards")
    p.add_argument("--val", type=Path, nargs="+", required=True, help="validation shards")
    p.add_argument("--out-dir", type=Path, required=True, help="checkpoint/log folder")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch-size", type=int, default=8192)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-body-normal", action="store_true",
                   help='the paper\'s "w/o F_n^b" ablation')
    p.add_argument("--no-silhouette", action="store_true",
                   help="ICON's 7-d feature alone, without the two silhouette channels")
    p.add_argument("--view-stride", type=int, default=1,
                   help="use every k-th view of each subject")
    p.add_argument("--domain-samples", type=int, default=4096,
                   help="extra points per view where reconstruction queries the function")

    p = add("train-normals", _cmd_train_normals,
            "train (or resume) G_front / G_back and their no-body-prior ablation")
    p.add_argument("--train", type=Path, nargs="+", required=True, help="training shards")
    p.add_argument("--val", type=Path, nargs="+", required=True, help="validation shards")
    p.add_argument("--out-dir", type=Path, required=True, help="checkpoint/log folder")
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--l1-control-steps", type=int, default=0,
                   help="also train an L1-only front network for N steps (loss control)")
    p.add_argument("--no-ablation", action="store_true",
                   help="skip the network pair without the body prior")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto")

    p = add("animate", _cmd_animate,
            "drive an avatar with a video subject's fitted motion (MP4 + animated GLB)")
    p.add_argument("--avatar", type=Path, required=True,
                   help="the avatar stage's folder of subject A (results/A/avatar)")
    p.add_argument("--motion", type=Path, required=True,
                   help="the results folder of video subject B (results/B)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: results/A/animated/B)")
    p.add_argument("--fps", type=float, default=None,
                   help="frames per second (default: the rate of B's frames)")
    p.add_argument("--smooth", type=float, default=None,
                   help="temporal smoothing of the motion, Gaussian sigma in frames (0: none)")
    p.add_argument("--resolution", type=int, default=None,
                   help="marching-cubes grid of the video's posed meshes")
    p.add_argument("--size", type=int, default=None, help="the video's side in pixels")

    p = add("demo-input", _cmd_demo_input, f"render a demo video OUT_DIR/{DEMO_VIDEO_NAME}")
    p.add_argument("out_dir", type=Path)
    p.add_argument("--frames", type=int, default=None, help="number of frames")
    p.add_argument("--size", type=int, default=None, help="frame side in pixels")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``icon`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if RUN_COMMAND in argv and all(a.startswith("-") for a in argv[:argv.index(RUN_COMMAND)]):
        # Everything after `run` belongs to snakemake, options included, in order.
        split = argv.index(RUN_COMMAND) + 1
        args = parser.parse_args(argv[:split])
        args.snakemake_args = argv[split:]
    else:
        args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except Exception as exc:
        message = _user_message(exc)
        if message is None:
            raise
        message = message.replace("\n", "\n  ")
        print(f"icon {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
