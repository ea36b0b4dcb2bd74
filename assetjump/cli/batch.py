"""``assetjump batch SOURCES... -o OUT_DIR``: process many assets on Dask or a process pool."""

from __future__ import annotations

import argparse

HELP = "run `process` over many assets (globs, folders, @file-lists) in parallel"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sources", nargs="+", help="files, globs, folders or @list.txt")
    parser.add_argument("-o", "--output", required=True, metavar="OUT_DIR")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="running Dask scheduler, e.g. tcp://host:8786 (default: a local "
                             "cluster of worker processes)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: CPUs)")
    parser.add_argument("--no-dask", action="store_true",
                        help="use a local process pool even when Dask is installed")
    parser.add_argument("--config", metavar="FILE", help="TOML or JSON pipeline options")
    parser.add_argument("--seed", type=int, help="random seed (overrides the config)")


def run(args: argparse.Namespace) -> int:
    from ..batch import batch
    from ..pipeline import load_options
    from ._main import emit
    from ._progress import Progress

    opts = load_options(args.config, {"seed": args.seed} if args.seed is not None else {})
    bar = Progress(args)
    try:
        summary = batch(args.sources, args.output, opts, scheduler=args.scheduler,
                        workers=args.workers, use_dask=False if args.no_dask else None,
                        progress=bar)
    finally:
        bar.close()
    lines = [f"{summary.backend} with {summary.workers} worker(s): "
             f"{len(summary.succeeded)} succeeded, {len(summary.failed)} failed, "
             f"{len(summary.skipped)} up to date, {summary.seconds:.1f} s"]
    lines += [f"  note: {n}" for n in summary.notes]
    lines += [f"  FAILED {f['error']}" for f in summary.failed]
    emit(args, summary.to_json(), "\n".join(lines))
    return 1 if summary.failed else 0
