"""``assetjump plugins``: formats, their capabilities, and plugins that failed to load."""

from __future__ import annotations

import argparse

HELP = "list file formats (built-in and plugins), what they read and write, failed plugins"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    from ..formats import _registry
    from ._main import emit

    formats = _registry.describe()
    failed = _registry.failed_plugins()
    lines = [f"{'format':8} {'suffixes':28} {'reads':20} {'writes':28} origin"]
    for f in formats:
        lines.append(f"{f['name']:8} {' '.join(f['suffixes']):28} {','.join(f['reads']) or '-':20} "
                     f"{','.join(f['writes']) or '-':28} {f['origin']}")
    for name, why in failed.items():
        lines.append(f"FAILED {name}: {why}")
    emit(args, {"formats": formats, "failed": failed}, "\n".join(lines))
    return 0
