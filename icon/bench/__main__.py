"""``python -m icon.bench NAME`` (render, synth, hps, implicit, normals, frame, refine_tune,
avatar, eval): the last line is JSON."""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import sys

BENCHES = {"render": "icon.bench.render", "synth": "icon.bench.synth", "hps": "icon.bench.hps",
           "implicit": "icon.bench.implicit", "normals": "icon.bench.normals",
           "frame": "icon.bench.frame", "refine_tune": "icon.bench.refine_tune",
           "avatar": "icon.bench.avatar", "eval": "icon.bench.eval"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m icon.bench", description=__doc__)
    parser.add_argument("name", choices=sorted(BENCHES), help="which benchmark")
    parser.add_argument("--repeats", type=int, default=15,
                        help="timed runs (median), where the benchmark repeats")
    args = parser.parse_args(argv)
    module = importlib.import_module(BENCHES[args.name])
    print(f"running benchmark {args.name!r} ...", file=sys.stderr, flush=True)
    accepts = inspect.signature(module.run).parameters
    result = module.run(**({"repeats": args.repeats} if "repeats" in accepts else {}))
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
