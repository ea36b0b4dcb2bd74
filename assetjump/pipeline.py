"""``aj.process``: one call for build systems (analysis assets, sequences, pictures, report).

A build step calls ``process(source, out_dir, options)`` and gets a :class:`Report` that
names every output with its size, the time of every stage, the parameters and seed, any
warnings, and the library versions: the same JSON the CLI prints with ``--json``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ._json import jsonable
from ._version import __version__
from .errors import AssetJumpError

log = logging.getLogger("assetjump.pipeline")

__all__ = ["DEFAULT_OPTIONS", "Report", "load_options", "process"]

#: ``progress(stage, done, total)``: called as work advances (the CLI draws bars from it).
ProgressFn = Callable[[str, int, int], None]

#: Every option ``process`` understands, with its default. A config file (TOML or JSON)
#: overrides any subset; unknown keys are an error so a typo never passes silently.
DEFAULT_OPTIONS: dict[str, Any] = {
    "read": {},  # reader options: mesh, clip, fps, space
    "analysis": {"n_components": 10, "n_velocity_components": 5},
    "analysis_formats": ["usda", "glb"],
    "sequences": [
        {"name": "long", "seconds": 30.0},
        {"name": "loop", "loop_length": "auto"},
    ],
    "sequence_format": "glb",
    # glTF outputs: "auto" (quantize for .glb, none for .gltf), "none", "quantize", "meshopt"
    "compression": "auto",
    "seed": 0,
    "contact_sheet": {"count": 16, "size": 192},
    "figure": True,
    # the motion-quality probe of the analysis in the report (analysis.quality); false skips it
    "quality": True,
}


@dataclass
class Report:
    """What :func:`process` did: JSON-able via :meth:`to_json` (schema in schemas/)."""

    source: str
    out_dir: str
    inputs: list[dict[str, Any]] = field(default_factory=list)
    outputs: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    analysis: dict[str, Any] = field(default_factory=dict)
    sequences: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)
    schema_version: int = 1

    def to_json(self) -> dict[str, Any]:
        """The report as plain JSON types."""
        return jsonable(asdict(self))

    def output(self, kind: str) -> list[Path]:
        """Paths of the outputs of one kind ("analysis", "sequence", "sheet", "figure")."""
        return [Path(o["path"]) for o in self.outputs if o["kind"] == kind]


def _merge(base: dict[str, Any], over: Mapping[str, Any], where: str) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if key not in base:
            raise AssetJumpError(f"unknown option {where}{key!r} (known: {', '.join(base)})")
        if isinstance(base[key], dict) and key not in ("read", "analysis"):
            if not isinstance(value, Mapping):
                raise AssetJumpError(f"option {where}{key!r} must be a table")
            out[key] = _merge(base[key], value, f"{where}{key}.")
        elif isinstance(base[key], dict):
            if not isinstance(value, Mapping):
                raise AssetJumpError(f"option {where}{key!r} must be a table")
            out[key] = {**base[key], **value}  # engine options are checked by the engines
        else:
            out[key] = value
    return out


def load_options(path: str | os.PathLike[str] | None = None,
                 overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Options from a TOML or JSON config file, merged over :data:`DEFAULT_OPTIONS`.

    Parameters
    ----------
    path : path-like, optional
        ``.toml`` or ``.json`` file whose keys are a subset of DEFAULT_OPTIONS.
    overrides : mapping, optional
        Applied after the file (the CLI's explicit flags).
    """
    options = json.loads(json.dumps(DEFAULT_OPTIONS))
    if path is not None:
        p = Path(path)
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise AssetJumpError(f"cannot read config ({exc.strerror})", p) from None
        try:
            if p.suffix.lower() == ".toml":
                if sys.version_info >= (3, 11):
                    import tomllib
                else:  # Python 3.10
                    import tomli as tomllib
                data = tomllib.loads(raw.decode("utf-8"))
            else:
                data = json.loads(raw.decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise AssetJumpError(f"invalid config: {exc}", p) from None
        if not isinstance(data, dict):
            raise AssetJumpError("config must be a table/object at the top level", p)
        try:
            options = _merge(options, data, "")
        except AssetJumpError as exc:
            raise AssetJumpError(exc.message, p) from None
    if overrides:
        options = _merge(options, overrides, "")
    return options


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"assetjump": __version__}
    for dist in ("numpy", "scipy", "usd-core", "pygltflib", "OpenImageIO"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _file_record(path: Path, kind: str, **extra: Any) -> dict[str, Any]:
    return {"path": str(path), "kind": kind, "bytes": path.stat().st_size, **extra}


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextmanager
def _collect_warnings(report: Report) -> Iterator[None]:
    import warnings

    handler = _Collect()
    root = logging.getLogger("assetjump")
    root.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield
        report.warnings.extend(str(w.message) for w in caught)
    finally:
        root.removeHandler(handler)
        report.warnings.extend(handler.messages)


def _auto_loop_length(analysis: Any, wanted: Any) -> int | None:
    table = analysis.loop_table
    if len(table) == 0:
        return None
    if wanted == "auto":
        # the loop of at least half the input length that is cheapest per frame
        lengths, costs = table.lengths, table.costs
        ok = lengths >= max(2, analysis.n_frames // 2)
        if not ok.any():
            ok = lengths == lengths.max()
        per = costs[ok] / lengths[ok]
        return int(lengths[ok][int(per.argmin())])
    return int(wanted)


def process(source: str | os.PathLike[str], out_dir: str | os.PathLike[str],
            options: Mapping[str, Any] | None = None, *,
            progress: ProgressFn | None = None) -> Report:
    """Analyse one asset and write everything a build publishes for it.

    Parameters
    ----------
    source : path-like
        Any readable animation (USD, glTF, npz, plugin formats).
    out_dir : path-like
        Created if missing. Outputs are named ``<stem>.jump.<fmt>``,
        ``<stem>.<sequence name>.<fmt>``, ``<stem>.sheet.png``, ``<stem>.jumpmap.png``.
    options : mapping, optional
        Overrides of :data:`DEFAULT_OPTIONS` (see :func:`load_options`).
    progress : callable, optional
        ``progress(stage, done, total)`` as stages advance.

    Returns
    -------
    Report
    """
    from . import formats
    from .analysis import analyze
    from .formats.gltf.compress import write_options
    from .render import contact_sheet
    from .render.figures import jump_map_figure, used_frames_figure
    from .synthesis import generate

    opts = load_options(None, options or {})
    if not isinstance(opts["quality"], bool):
        raise AssetJumpError(f"option 'quality' must be true or false, got {opts['quality']!r}")
    src = Path(source)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = src.name.split(".")[0] or "asset"
    seed = int(opts["seed"])
    report = Report(source=str(src), out_dir=str(out), parameters=opts, seed=seed,
                    versions=_versions())
    n_seq = len(opts["sequences"])
    stages = 4 + len(opts["analysis_formats"]) + 2 * n_seq
    done = 0

    def tick(stage: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(stage, done, stages)

    @contextmanager
    def timed(stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        log.info("%s: %s", src.name, stage)
        yield
        report.timings[stage] = report.timings.get(stage, 0.0) + time.perf_counter() - t0
        tick(stage)

    with _collect_warnings(report):
        with timed("read"):
            anim = formats.read(src, **opts["read"])
        report.inputs.append({"path": str(src), "bytes": src.stat().st_size,
                              "sha256": sha256_of(src), "frames": anim.n_frames,
                              "points": anim.n_points})
        with timed("analyze"):
            an = analyze(anim, **opts["analysis"])
        report.analysis = summarize(an, quality=opts["quality"])
        for fmt in opts["analysis_formats"]:
            with timed(f"write analysis .{fmt}"):
                dest = out / f"{stem}.jump.{fmt}"
                path = formats.write(an, dest, **write_options(dest, opts["compression"]))
            report.outputs.append(_file_record(path, "analysis"))
        first_seq = None
        for job in opts["sequences"]:
            job = dict(job)
            name = str(job.pop("name", "sequence"))
            job.setdefault("seed", seed)
            if "loop_length" in job:
                length = _auto_loop_length(an, job["loop_length"])
                if length is None:
                    report.warnings.append(f"{name}: the analysis has no loops; skipped")
                    tick("generate")
                    tick("write")
                    continue
                job["loop_length"] = length
            with timed(f"generate {name}"):
                seq = generate(an, **job)
            path = out / f"{stem}.{name}.{opts['sequence_format']}"
            with timed(f"write {name}"):
                formats.write(seq, path, **write_options(path, opts["compression"]))
            report.outputs.append(_file_record(path, "sequence", name=name))
            report.sequences.append({"name": name, "frames": seq.n_frames,
                                     "jumps": int(seq.transitions.shape[0]),
                                     "is_loop": bool(seq.is_loop), "seed": seq.seed,
                                     "path": str(path)})
            first_seq = first_seq or seq
        if opts["contact_sheet"]:
            with timed("contact sheet"):
                target = first_seq if first_seq is not None else an
                sheet = contact_sheet(target, out / f"{stem}.sheet.png", **opts["contact_sheet"])
            report.outputs.append(_file_record(Path(sheet), "sheet"))
        if opts["figure"]:
            with timed("figure"):
                fig = jump_map_figure(an, out / f"{stem}.jumpmap.png")
            report.outputs.append(_file_record(Path(fig), "figure"))
            if first_seq is not None:
                with timed("figure"):
                    fig = used_frames_figure(first_seq, out / f"{stem}.frames.png")
                report.outputs.append(_file_record(Path(fig), "figure"))
    return report


def summarize(an: Any, quality: bool = True) -> dict[str, Any]:
    """Short JSON summary of an analysis (what ``assetjump analyze`` prints).

    With ``quality`` it holds the motion-quality report of default random play and
    steering (:func:`assetjump.synthesis.quality.quality_report`) under ``"quality"``.
    """
    table = an.loop_table
    lengths = table.lengths.tolist()
    errors = {k: v for k, v in dict(an.errors).items() if k != "curve"}
    return {
        "frames": an.n_frames,
        "points": an.n_points,
        "components": an.n_components,
        "velocity_components": an.n_velocity_components,
        "explained_variance": float(an.explained_variance.sum()),
        "errors": errors,
        "compression_ratio": float(an.compression_ratio),
        "transitions": int(an.jump_map.nnz),
        "loop_lengths": {"count": len(lengths), "min": min(lengths, default=None),
                         "max": max(lengths, default=None),
                         "missing": table.missing_lengths().tolist()},
        "clips": [c.to_json() for c in an.clips],
        "diagnostics": dict(an.diagnostics),
        **({"quality": an.quality_report()} if quality else {}),
    }
