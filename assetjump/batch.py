"""Batch processing: :func:`assetjump.process` over many assets, one task per asset.

Runs on Dask distributed when it is installed (``pip install 'assetjump[distributed]'``): a
local cluster of worker *processes* by default (pxr and numpy hold the GIL), or any running
scheduler given by address. Without Dask a local process pool does the same work.

Each asset gets its own folder ``OUT_DIR/<stem>/`` with the outputs and ``report.json``;
the batch writes ``OUT_DIR/batch-summary.json``. A failing asset is recorded with its
one-line error and never stops the others. An asset whose ``report.json`` carries the same
key (SHA-256 of the input bytes, the options and the assetjump version) and whose outputs
all exist is skipped, so an interrupted batch resumes where it stopped.
"""

from __future__ import annotations

import glob
import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ._fileio import atomic_path
from ._version import __version__
from .errors import AssetJumpError

log = logging.getLogger("assetjump.batch")

__all__ = ["BatchSummary", "batch", "expand_sources", "task_key"]


@dataclass
class BatchSummary:
    """Outcome of a batch: JSON-able via :meth:`to_json`."""

    out_dir: str
    backend: str
    workers: int
    succeeded: list[dict[str, Any]] = field(default_factory=list)
    failed: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


def expand_sources(sources: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Files named by globs, folders (searched recursively) or ``@list.txt`` files.

    Returns
    -------
    list of Path
        Sorted, de-duplicated; folders contribute files with a readable suffix.
    """
    from .formats._registry import all_formats

    suffixes = tuple(s for spec in all_formats() if "animation" in spec.reads
                     for s in spec.suffixes)
    found: set[Path] = set()
    for item in sources:
        text = os.fspath(item)
        if text.startswith("@"):
            listing = Path(text[1:])
            try:
                lines = listing.read_text(encoding="utf-8").splitlines()
            except OSError as exc:
                raise AssetJumpError(f"cannot read file list ({exc.strerror})", listing) from None
            base = listing.parent
            found.update((base / ln.strip()).resolve() for ln in lines
                         if ln.strip() and not ln.lstrip().startswith("#"))
            continue
        p = Path(text)
        if p.is_dir():
            found.update(f.resolve() for f in p.rglob("*")
                         if f.is_file() and f.name.lower().endswith(suffixes))
        elif glob.has_magic(text):
            found.update(Path(m).resolve() for m in glob.glob(text, recursive=True)
                         if Path(m).is_file())
        else:
            found.add(p.resolve())  # a missing file fails as its own task, with its error
    return sorted(found)


def task_key(source: Path, options: Mapping[str, Any]) -> str:
    """SHA-256 over the input's bytes, the options and the assetjump version."""
    h = hashlib.sha256()
    h.update(__version__.encode())
    h.update(json.dumps(options, sort_keys=True, default=str).encode())
    try:
        with open(source, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        h.update(b"<unreadable>")
    return h.hexdigest()


def _up_to_date(folder: Path, key: str) -> bool:
    try:
        report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return report.get("key") == key and all(Path(o["path"]).exists()
                                            for o in report.get("outputs", []))


def run_one(source: str, folder: str, options: Mapping[str, Any], key: str) -> dict[str, Any]:
    """Process one asset (runs in a worker process); never raises for a bad asset."""
    from .pipeline import process

    t0 = time.perf_counter()
    try:
        report = process(source, folder, options).to_json()
    except AssetJumpError as exc:
        return {"source": source, "status": "failed", "error": str(exc),
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # a bug on one asset must not end the batch
        return {"source": source, "status": "failed",
                "error": f"{source}: internal error: {type(exc).__name__}: {exc}",
                "seconds": time.perf_counter() - t0}
    report["key"] = key
    target = Path(folder) / "report.json"
    with atomic_path(target) as tmp:
        tmp.write_text(json.dumps(report, indent=2, sort_keys=True), encoding="utf-8")
    return {"source": source, "status": "succeeded", "folder": folder, "report": str(target),
            "seconds": time.perf_counter() - t0, "timings": report["timings"]}


def _folders(sources: list[Path], out: Path) -> list[Path]:
    stems: dict[str, int] = {}
    for s in sources:
        stems[s.name.split(".")[0]] = stems.get(s.name.split(".")[0], 0) + 1
    folders = []
    for s in sources:
        stem = s.name.split(".")[0]
        if stems[stem] > 1:  # same name in different folders: keep them apart
            stem += "-" + hashlib.sha256(str(s).encode()).hexdigest()[:8]
        folders.append(out / stem)
    return folders


def batch(sources: Iterable[str | os.PathLike[str]], out_dir: str | os.PathLike[str],
          options: Mapping[str, Any] | None = None, *, scheduler: str | None = None,
          workers: int | None = None, use_dask: bool | None = None,
          progress: Callable[[str, int, int], None] | None = None) -> BatchSummary:
    """Run :func:`assetjump.process` on every source, in parallel worker processes.

    Parameters
    ----------
    sources : iterable of str or path-like
        Files, globs, folders or ``@file-list.txt``.
    out_dir : path-like
    options : mapping, optional
        Pipeline options (see :data:`assetjump.pipeline.DEFAULT_OPTIONS`).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    workers : int, optional
        Worker processes of the local cluster / pool (default: CPU count).
    use_dask : bool, optional
        Force (True) or avoid (False) Dask; by default used when importable.

    Returns
    -------
    BatchSummary
    """
    from .pipeline import load_options

    opts = load_options(None, options or {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = expand_sources(sources)
    if not files:
        raise AssetJumpError("no input assets found", out)
    n_workers = max(1, workers or os.cpu_count() or 1)
    have_dask = True
    try:
        import distributed  # noqa: F401
    except ImportError:
        have_dask = False
    if use_dask and not have_dask:
        from .errors import MissingDependencyError

        raise MissingDependencyError("Dask is not installed: pip install 'assetjump[distributed]'")
    dask = have_dask if use_dask is None else use_dask
    if scheduler and not dask:
        from .errors import MissingDependencyError

        raise MissingDependencyError("--scheduler needs Dask: pip install 'assetjump[distributed]'")
    summary = BatchSummary(str(out), "dask" if dask else "process-pool", n_workers)
    if not dask:
        summary.notes.append("Dask not installed; ran in a local process pool")

    todo: list[tuple[str, str, str]] = []
    for src, folder in zip(files, _folders(files, out), strict=True):
        key = task_key(src, opts)
        if _up_to_date(folder, key):
            summary.skipped.append({"source": str(src), "folder": str(folder)})
        else:
            todo.append((str(src), str(folder), key))
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    if todo:
        results = (_run_dask if dask else _run_pool)(todo, opts, scheduler, n_workers, progress)
    summary.seconds = time.perf_counter() - t0
    for r in sorted(results, key=lambda r: r["source"]):
        (summary.succeeded if r["status"] == "succeeded" else summary.failed).append(r)
    with atomic_path(out / "batch-summary.json") as tmp:
        tmp.write_text(json.dumps(summary.to_json(), indent=2, sort_keys=True), encoding="utf-8")
    return summary


def _run_pool(todo: list[tuple[str, str, str]], opts: Mapping[str, Any], scheduler: str | None,
              n_workers: int, progress: Callable[[str, int, int], None] | None
              ) -> list[dict[str, Any]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: forking a process that already loaded pxr is not safe
    ctx = multiprocessing.get_context("spawn")
    results = []
    with _worker_threads(n_workers), ProcessPoolExecutor(max_workers=n_workers,
                                                         mp_context=ctx) as pool:
        futures = [pool.submit(run_one, s, f, opts, k) for s, f, k in todo]
        for i, fut in enumerate(as_completed(futures), 1):
            results.append(fut.result())
            if progress:
                progress(results[-1]["source"], i, len(todo))
    return results


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _worker_threads(n_workers: int) -> Iterator[None]:
    """Share the cores between worker processes (as Dask's nanny does for its workers).

    Without this every worker's BLAS starts one thread per core and N workers fight over
    the same cores. Spawned workers inherit the environment, so it is set around the pool.
    """
    threads = str(max(1, (os.cpu_count() or 1) // n_workers))
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, threads)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_dask(todo: list[tuple[str, str, str]], opts: Mapping[str, Any], scheduler: str | None,
              n_workers: int, progress: Callable[[str, int, int], None] | None
              ) -> list[dict[str, Any]]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.WARNING)
        client = Client(cluster)
    try:
        futures = [client.submit(run_one, s, f, dict(opts), k, key=f"assetjump-{k[:16]}-{i}",
                                 pure=False) for i, (s, f, k) in enumerate(todo)]
        results = []
        for i, fut in enumerate(as_completed(futures), 1):
            results.append(fut.result())
            if progress:
                progress(results[-1]["source"], i, len(todo))
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
