"""Format registry: built-in formats as data, third-party formats by entry point.

A format is a module with ``SUFFIXES`` and any of these functions::

    read(path, **options) -> Animation
    read_analysis(path, **options) -> Analysis
    write(obj, path, **options) -> None   # obj: Animation, Analysis or Sequence

Built-ins are declared below and imported only when used. Third-party packages declare an
entry point in the group ``assetjump.formats`` whose name is the format name and whose
value is the module (``myfmt = "mypkg.assetjump_fmt"``). A plugin that fails to import is
recorded in :func:`failed_plugins` and raises :class:`PluginLoadError` only when used.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import PluginLoadError, UnknownFormatError

__all__ = [
    "ENTRY_POINT_GROUP", "FormatSpec", "all_formats", "failed_plugins", "find_format", "lookup",
]

ENTRY_POINT_GROUP = "assetjump.formats"


@dataclass(frozen=True)
class FormatSpec:
    """Description of one format; ``module`` is imported lazily on first use."""

    name: str
    suffixes: tuple[str, ...]
    module: str
    reads: tuple[str, ...] = ("animation",)  # kinds: "animation", "analysis"
    writes: tuple[str, ...] = ()  # kinds: "animation", "analysis", "sequence"
    description: str = ""
    origin: str = "builtin"

    def load(self) -> ModuleType:
        """Import the module (cached by Python); failures become PluginLoadError."""
        try:
            return importlib.import_module(self.module)
        except Exception as exc:  # any import failure of a plugin is reported, not fatal
            raise PluginLoadError(
                f"format {self.name!r} ({self.module}) failed to import: "
                f"{type(exc).__name__}: {exc}"
            ) from exc


BUILTINS: tuple[FormatSpec, ...] = (
    FormatSpec(
        "usd", (".usd", ".usda", ".usdc", ".usdz"), "assetjump.formats.usd",
        reads=("animation", "analysis"), writes=("animation", "analysis", "sequence"),
        description="OpenUSD: time-sampled or UsdSkel meshes; analysis as blend shapes",
    ),
    FormatSpec(
        "gltf", (".gltf", ".glb"), "assetjump.formats.gltf",
        reads=("animation", "analysis"), writes=("animation", "analysis", "sequence"),
        description="glTF 2.0: morph and skinned animations; analysis as morph targets",
    ),
    FormatSpec(
        "npz", (".npz",), "assetjump.formats.npz",
        reads=("animation", "analysis"), writes=("animation", "analysis"),
        description="NumPy archive: lossless native form for tests and caches",
    ),
)

_plugins: list[FormatSpec] | None = None
_failed: dict[str, str] = {}


def _entry_point_specs() -> list[FormatSpec]:
    global _plugins
    if _plugins is not None:
        return _plugins
    from importlib.metadata import entry_points

    specs: list[FormatSpec] = []
    builtin_names = {b.name for b in BUILTINS}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in builtin_names:
            _failed[ep.name] = f"{ep.value}: name clashes with a built-in format"
            continue
        module_name = ep.value.split(":")[0]
        try:
            module = importlib.import_module(module_name)
            suffixes = tuple(s.lower() for s in module.SUFFIXES)
        except Exception as exc:  # broken plugins are listed, never fatal at startup
            _failed[ep.name] = f"{module_name}: {type(exc).__name__}: {exc}"
            continue
        reads = tuple(k for k, fn in (("animation", "read"), ("analysis", "read_analysis"))
                      if hasattr(module, fn))
        writes = (tuple(getattr(module, "WRITES", ("animation",)))
                  if hasattr(module, "write") else ())
        specs.append(FormatSpec(ep.name, suffixes, module_name, reads, writes,
                                str(getattr(module, "DESCRIPTION", "")), origin="plugin"))
    _plugins = specs
    return specs


def reset_plugins() -> None:
    """Forget discovered plugins (tests change sys.path and rescan)."""
    global _plugins
    _plugins = None
    _failed.clear()


def all_formats() -> tuple[FormatSpec, ...]:
    """Built-in formats followed by successfully discovered plugins."""
    return BUILTINS + tuple(_entry_point_specs())


def failed_plugins() -> dict[str, str]:
    """Plugins that failed to load: ``{name: reason}``."""
    _entry_point_specs()
    return dict(_failed)


def _suffix_of(path: Path) -> str:
    return "".join(path.suffixes).lower()


def find_format(
    path: str | os.PathLike[str] | None = None,
    format: str | None = None,
    kind: str | None = None,
    mode: str = "read",
) -> tuple[FormatSpec, ModuleType]:
    """:func:`lookup` the format, then import its module."""
    spec = lookup(path, format, kind, mode)
    return spec, spec.load()


def lookup(
    path: str | os.PathLike[str] | None = None,
    format: str | None = None,
    kind: str | None = None,
    mode: str = "read",
) -> FormatSpec:
    """Find the format for ``path`` (longest matching suffix) or by name, without importing.

    Parameters
    ----------
    path : path-like, optional
    format : str, optional
        Explicit format name; wins over the suffix.
    kind : {"animation", "analysis", "sequence"}, optional
        What is read or written; checked against the format's capabilities.
    mode : {"read", "write"}
    """
    specs = all_formats()
    spec: FormatSpec | None = None
    if format is not None:
        spec = next((s for s in specs if s.name == format.lower()), None)
        if spec is None:
            if format.lower() in _failed:
                raise PluginLoadError(f"format plugin {format!r} failed: {_failed[format.lower()]}")
            names = ", ".join(s.name for s in specs)
            raise UnknownFormatError(f"unknown format {format!r} (known: {names})", path)
    else:
        if path is None:
            raise UnknownFormatError("need a path or an explicit format")
        full = _suffix_of(Path(path))
        best = -1
        for s in specs:
            for suf in s.suffixes:
                if full.endswith(suf) and len(suf) > best:
                    spec, best = s, len(suf)
        if spec is None:
            known = ", ".join(sorted({x for s in specs for x in s.suffixes}))
            hint = f"; failed plugins: {', '.join(_failed)}" if _failed else ""
            raise UnknownFormatError(
                f"no format reads/writes suffix {Path(path).suffix or '(none)'!r} "
                f"(known: {known}{hint})", path)
    caps = spec.reads if mode == "read" else spec.writes
    if kind is not None and kind not in caps:
        raise UnknownFormatError(f"format {spec.name!r} cannot {mode} {kind}", path)
    return spec


def describe() -> list[dict[str, Any]]:
    """JSON-able description of every format, for ``assetjump plugins``."""
    return [
        {"name": s.name, "suffixes": list(s.suffixes), "reads": list(s.reads),
         "writes": list(s.writes), "origin": s.origin, "module": s.module,
         "description": s.description}
        for s in all_formats()
    ]
