"""``python -m icon.bench NAME`` (render, synth, hps, implicit, normals, frame, refine_tune,
avatar, avatar_real, eval, real, robust, resume, throughput): the last line is JSON. A bench with
options of its own (an ``add_arguments(parser)`` function) takes them after its name
(``python -m icon.bench real --help``)."""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import sys

BENCHES = {"render": "icon.bench.render", "synth": "icon.bench.synth", "hps": "icon.bench.hps",
           "implicit": "icon.bench.implicit", "normals": "icon.bench.normals",
           "frame": "icon.bench.frame", "refine_tune": "icon.bench.refine_tune",
           "avatar": "icon.bench.avatar", "avatar_real": "icon.bench.avatar_real",
           "eval": "icon.bench.eval",
           "real": "icon.bench.real", "robust": "icon.bench.robust",
           "resume": "icon.bench.resume", "throughput": "icon.bench.throughput"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m icon.bench", description=__doc__,
                                     add_help=False)
    parser.add_argument("name", nargs="?", choices=sorted(BENCHES), help="which benchmark")
    parser.add_argument("--repeats", type=int, default=15,
                        help="timed runs (median), where the benchmark repeats")
    parser.add_argument("-h", "--help", action="store_true", help="show this help and exit")
    args, rest = parser.parse_known_args(argv)
    if args.name is None:
        if args.help:
            parser.print_help()
            return 0
        parser.error("which benchmark? (the name is required)")
    module = importlib.import_module(BENCHES[args.name])
    options: dict = {}
    if hasattr(module, "add_arguments"):  # the bench's own options
        own = argparse.ArgumentParser(prog=f"python -m icon.bench {args.name}",
                                      description=module.__doc__.splitlines()[0])
        module.add_arguments(own)
        options = vars(own.parse_args(rest + (["--help"] if args.help else [])))
    elif args.help:
        parser.print_help()
        return 0
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    print(f"running benchmark {args.name!r} ...", file=sys.stderr, flush=True)
    accepts = inspect.signature(module.run).parameters
    if "repeats" in accepts:
        options["repeats"] = args.repeats
    result = module.run(**options)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
