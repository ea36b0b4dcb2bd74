"""argparse frame and the one error boundary (rez style).

Each subcommand is a module in this package listed in ``COMMANDS``, with ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. It is imported only when the parser
is built, and heavy libraries only inside ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

from .._version import __version__
from ..errors import AssetJumpError

log = logging.getLogger("assetjump")

#: subcommand name -> module under assetjump.cli
COMMANDS: dict[str, str] = {
    "inspect": "assetjump.cli.inspect",
    "analyze": "assetjump.cli.analyze",
    "generate": "assetjump.cli.generate",
    "process": "assetjump.cli.process",
    "batch": "assetjump.cli.batch",
    "demo": "assetjump.cli.demo",
    "plugins": "assetjump.cli.plugins",
    "validate": "assetjump.cli.validate",
    "thumbnails": "assetjump.cli.thumbnails",
    "plot": "assetjump.cli.plot",
    "view": "assetjump.cli.view",
}


class UsageError(Exception):
    """Bad command-line usage discovered after parsing (exit code 2)."""


def _common() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("common options")
    g.add_argument("--json", action="store_true", help="print a machine-readable JSON report")
    g.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    g.add_argument("-q", "--quiet", action="store_true", help="only errors; no progress bars")
    g.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    return common


def build_parser() -> argparse.ArgumentParser:
    common = _common()
    parser = argparse.ArgumentParser(
        prog="assetjump",
        description="Endless and fixed-length mesh animation from USD and glTF assets.",
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"assetjump {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP, parents=[common],
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _setup_logging(args: argparse.Namespace) -> None:
    level = logging.ERROR if args.quiet else (logging.DEBUG if args.verbose > 1 else
                                             logging.INFO if args.verbose else logging.WARNING)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("assetjump: %(levelname)s: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


def emit(args: argparse.Namespace, report: dict[str, Any], text: str) -> None:
    """Print the JSON report with ``--json``, else the human text (unless ``-q``)."""
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(report, indent=2, sort_keys=True, default=str) + "\n")
    elif not getattr(args, "quiet", False) and text:
        sys.stdout.write(text.rstrip("\n") + "\n")


def _limit_memory() -> None:
    """Cap the address space at ``$ASSETJUMP_MEMORY_LIMIT`` (bytes, or with K/M/G/T).

    usd-core allocates whatever a corrupt crate file claims; under a cap that becomes a
    clean error (exit 1) instead of the process being OOM-killed. Off when unset.
    """
    import os

    value = os.environ.get("ASSETJUMP_MEMORY_LIMIT", "").strip()
    if not value:
        return
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(value[-1:].upper())
    try:
        limit = int(float(value[:-1] if scale else value) * (scale or 1))
    except ValueError:
        raise UsageError(f"ASSETJUMP_MEMORY_LIMIT={value!r}: expected bytes or e.g. 8G"
                         ) from None
    try:
        import resource

        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        if hard != resource.RLIM_INFINITY:
            limit = min(limit, hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, ValueError, OSError) as exc:  # no resource module on Windows
        log.warning("ASSETJUMP_MEMORY_LIMIT ignored: %s", exc)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 failure, 2 usage, 130 interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 on --help/--version
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    _setup_logging(args)
    try:
        _limit_memory()
        return int(args._run(args))
    except UsageError as exc:
        sys.stderr.write(f"assetjump {args.command}: error: {exc}\n")
        return 2
    except AssetJumpError as exc:
        if args.debug:
            import traceback

            traceback.print_exc()
        sys.stderr.write(f"assetjump: error: {exc}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("assetjump: interrupted\n")
        return 130
    except Exception as exc:  # the one boundary: never a traceback unless --debug
        if args.debug:
            import traceback

            traceback.print_exc()
        msg = str(exc).splitlines()[0] if str(exc) else ""
        sys.stderr.write(
            f"assetjump: internal error: {type(exc).__name__}: {msg} (rerun with --debug)\n")
        return 1
