"""Command-line flags generated from the engines' options dataclasses.

Every field of an options dataclass becomes ``--field-name`` with its type, its default
(shown by ``--help``) and the first sentence of its numpydoc description, so the CLI can
never drift from the engine.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from typing import Any


def _value(text: str) -> Any:
    """int, then float, then the string itself (for options like ``int | "auto"``)."""
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _docs(cls: type) -> dict[str, str]:
    """Attribute descriptions from a numpydoc ``Attributes`` section."""
    doc = cls.__doc__ or ""
    out: dict[str, str] = {}
    for m in re.finditer(r"^    (\w+(?:, \w+)*) : [^\n]*\n((?:        [^\n]*\n?)+)", doc, re.M):
        text = " ".join(line.strip() for line in m.group(2).splitlines())
        first = text.split(". ")[0].rstrip(".")
        for name in m.group(1).split(", "):
            out[name] = first.replace("%", "%%")
    return out


def add_dataclass_options(parser: argparse.ArgumentParser, cls: type, title: str,
                          skip: tuple[str, ...] = (), dest_prefix: str = "opt_") -> None:
    """Add one flag per dataclass field; unset flags are absent from the namespace."""
    group = parser.add_argument_group(title)
    docs = _docs(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.name.startswith("_"):
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        flag = "--" + f.name.replace("_", "-")
        help_ = f"{docs.get(f.name, '')} (default: {default})"
        dest = dest_prefix + f.name
        if isinstance(default, bool):
            group.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                               default=argparse.SUPPRESS, help=help_)
        else:
            group.add_argument(flag, dest=dest, type=_value, default=argparse.SUPPRESS,
                               metavar=f.name.upper(), help=help_)


def collected(args: argparse.Namespace, dest_prefix: str = "opt_") -> dict[str, Any]:
    """The options the user actually gave, by field name."""
    return {k[len(dest_prefix):]: v for k, v in vars(args).items() if k.startswith(dest_prefix)}


def add_root_option(parser: Any) -> None:
    """``--root PRIM_PATH``: the USD prim whose subtree is read (default: the default prim)."""
    parser.add_argument("--root", metavar="PRIM_PATH",
                        help="USD: read the animated meshes under this prim (default: the "
                             "default prim)")


def add_compression_option(parser: Any, default: str | None, default_help: str) -> None:
    """``--compression {auto,none,quantize,meshopt}``: glTF geometry compression."""
    parser.add_argument("--compression", choices=("auto", "none", "quantize", "meshopt"),
                        default=default,
                        help=f"glTF geometry compression ({default_help}); meshopt needs a "
                             "meshopt decoder in the engine")
