"""Reproduce the paper's results on real assets and write ``docs/paper-reproduction.md``.

Run from the project root (the real assets are read from ``../shared/data``)::

    python3 benchmarks/paper.py                     # full run: docs/paper-reproduction.md,
                                                    # docs/paper-reproduction.json, docs/*.png
    python3 benchmarks/paper.py --reduced --json /tmp/reduced.json   # the CI subset
    python3 benchmarks/paper.py --reduced --check docs/paper-reproduction.json
    python3 benchmarks/paper.py --render-only docs/paper-reproduction.json   # text only

What it measures (every number in the document comes from this script):

1. Table 1: ``E(c)`` and ``E*(c)`` (eq. 12-13, sums over frames as the paper defines
   them), their per-frame means and the KG error, for ``c`` in {1, 2, 5, 10, 20} capped by
   the data's rank (at most ``l - 1``), on the real assets and on synthetic animations of
   the paper's two sizes; the compression ratio at ``c = 10`` (``c* = 5``) with its formula.
2. Figures 2 and 3: drawn by ``assetjump plot`` (run in-process through the CLI entry
   point) from analyses written to ``.npz``.
3. A sigma sweep and a q/q* sweep on the Fox (all clips): distinct transitions used, mean
   blend length, fraction of output frames inside blends, frames shown, and the "pop"
   measure (largest per-frame vertex motion in the output / the input's largest).
4. Timing of each stage on this machine (read, PCA, whole analysis, generation,
   reconstruction frames per second).

The reduced setting (``--reduced``) computes a subset of exactly the same rows (same
options, same seeds), without figures and timing, so its numbers can be compared with the
committed full table (``--check``, and ``tests/test_paper.py``). The Markdown is a pure
function of the JSON (:func:`render_markdown`), so the committed document can be checked
against the committed table too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
DOCS = ROOT / "docs"

COMPONENTS = (1, 2, 5, 10, 20)
#: the paper's Table 1 (its column of component counts was lost in extraction)
PAPER_TABLE = {
    "avatar": {"E": [25.06, 4.96, 1.63, 0.99], "E_star": [188.55, 121.25, 48.49, 26.09]},
    "skeleton": {"E": [31.79, 16.19, 8.042, 5.09], "E_star": [172.14, 151.95, 92.76, 73.82]},
}
PAPER_COMPRESSION = {"avatar": "1:15 (9.2 MB)", "skeleton": "1:13 (5.6 MB)"}
PAPER_SIZES = {"avatar": (115, 20948), "skeleton": (190, 12427)}

#: (key, label, path under ../shared/data or a synthetic generator, reader options, in CI)
ASSETS: list[dict[str, Any]] = [
    {"key": "fox_walk", "label": "Fox, clip Walk", "path": "gltf/Fox/Fox.glb",
     "read": {"clip": "Walk"}, "reduced": True},
    {"key": "fox_all", "label": "Fox, all clips (Survey, Walk, Run)", "path": "gltf/Fox/Fox.glb",
     "read": {}, "reduced": True},
    {"key": "morph_sphere", "label": "AnimatedMorphSphere",
     "path": "gltf/AnimatedMorphSphere/AnimatedMorphSphere.gltf", "read": {}, "reduced": True},
    {"key": "morph_stress", "label": "MorphStressTest (3 clips)",
     "path": "gltf/MorphStressTest/MorphStressTest.gltf", "read": {}, "reduced": False},
    {"key": "rigged_glb", "label": "RiggedSimple (glTF)",
     "path": "gltf/RiggedSimple/RiggedSimple.glb", "read": {}, "reduced": True},
    {"key": "rigged_usdz", "label": "RiggedSimple (USDZ, UsdSkel baked)",
     "path": "usd/RiggedSimple.usdz", "read": {}, "reduced": True},
    {"key": "synthetic_avatar", "label": "synthetic, AVATAR size (paper_avatar)",
     "synthetic": "paper_avatar", "read": {}, "reduced": False},
    {"key": "synthetic_skeleton", "label": "synthetic, SKELETON size (paper_skeleton)",
     "synthetic": "paper_skeleton", "read": {}, "reduced": False},
]

#: the sweeps run on these assets: (key, label, reader options, in the reduced setting)
SWEEP_ASSETS: tuple[tuple[str, str, dict[str, Any], bool], ...] = (
    ("fox_survey", "Fox, clip Survey", {"clip": "Survey"}, True),
    ("fox_all", "Fox, all clips (Survey, Walk, Run)", {}, False),
)
SWEEP_PATH = "gltf/Fox/Fox.glb"
#: blend settings compared at one sigma where pops occur (full run, first sweep asset)
BLENDS = ((0, "crossfade"), (3, "crossfade"), ("auto", "crossfade"), (3, "freeze"),
          ("auto", "freeze"))
BLEND_SIGMA = 1.0
#: sigma of the Survey clip's Figure 3 (inside the stable window of its sweep)
FIG3_SIGMA = 0.3
SWEEP_FRAMES = 3000
SWEEP_SEED = 0
SWEEP_BLEND = "auto"
SIGMAS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0)
#: (q, q*); eq. 8: q = 1 drops the position term, q* = 1 the velocity term
QS = ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5), (0.9, 0.9))
#: pop above this marks an unstable setting (a jump moves vertices 50% further in one
#: frame than the input ever does)
POP_LIMIT = 1.5
#: fewer distinct transitions than this in SWEEP_FRAMES output frames: the walk repeats
MIN_TRANSITIONS = 5
#: frames reconstructed per timing run (the first of a 10,000-frame generated sequence)
RECON_FRAMES = 2000


# ---------------------------------------------------------------------------- helpers


def _load(asset: dict[str, Any]):
    import assetjump as aj
    from assetjump.testing import synthetic

    if "synthetic" in asset:
        return getattr(synthetic, asset["synthetic"])()
    path = DATA / asset["path"]
    if not path.is_file():
        raise FileNotFoundError(f"{path}: real asset missing (expected ../shared/data)")
    return aj.read(path, **asset["read"])


def _best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def _f(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def _segments(anim):
    from assetjump.analysis._segments import Segments

    return Segments.from_clips(anim.n_frames, anim.clips)


def pca_curves(anim, cmax: int) -> tuple[Any, dict[str, Any]]:
    """The engine's PCA with ``cmax`` components and its error report.

    Returns the PCAResult and :func:`assetjump.analysis.metrics.errors` of it (E, E* curves
    for every count up to the kept one).
    """
    from assetjump.analysis import eigenframes, metrics

    opts = eigenframes.PCAOptions(n_components=cmax, n_velocity_components=cmax,
                                  normals="none")
    pca = eigenframes.eigenframes(anim.points, _segments(anim), options=opts)
    return pca, metrics.errors(pca, metrics.MetricsOptions(per_frame=False))


def _truncate(pca, c: int, cv: int):
    """The PCA result restricted to its first ``c`` / ``cv`` components (for KG at c)."""
    return dataclasses.replace(
        pca,
        weights=pca.weights[:, :c], eigenframes=pca.eigenframes[:c],
        gram_eigenvalues=pca.gram_eigenvalues[:c],
        velocity_weights=pca.velocity_weights[:, :cv],
        velocity_eigenframes=pca.velocity_eigenframes[:cv],
        velocity_gram_eigenvalues=pca.velocity_gram_eigenvalues[:cv],
    )


def pooled_velocity_error(pca, cv: int) -> float | None:
    """``sum_i |v_i - v~_i|^2 / sum_i |v_i|^2`` over eq. 13's frames (a ratio of totals).

    Not in the paper: a diagnostic that, unlike E*, is not dominated by nearly still
    frames whose tiny ``|v_i|^2`` makes their relative error explode.
    """
    from assetjump.analysis.metrics import summed_frames

    fr = summed_frames(pca.n_frames)
    res = pca.velocity_centered_sq - np.sum(pca.velocity_weights[:, :cv] ** 2, axis=1)
    den = float(np.sum(pca.velocity_sq[fr]))
    return float(np.sum(np.maximum(res[fr], 0.0)) / den) if den > 0 else None


# ---------------------------------------------------------------------------- Table 1


def table_row(asset: dict[str, Any], anim) -> dict[str, Any]:
    """Table 1 and the compression ratio at c = 10 for one animation."""
    import assetjump as aj
    from assetjump.analysis import metrics

    l = anim.n_frames
    pca, rep = pca_curves(anim, min(max(COMPONENTS), l - 1))
    curve = rep["curve"]
    rank, vrank = len(curve["c"]), len(curve["c_star"])
    rows = []
    for c in COMPONENTS:
        if c > l - 1:
            continue
        ci, cvi = min(c, rank), min(c, vrank)
        sub = metrics.errors(_truncate(pca, ci, cvi), metrics.MetricsOptions(per_frame=False))
        rows.append({
            "c": c, "c_used": ci, "c_star_used": cvi,
            "E": curve["E"][ci - 1], "E_mean": curve["E_mean"][ci - 1],
            "E_star": curve["E_star"][cvi - 1] if cvi else None,
            "E_star_mean": curve["E_star_mean"][cvi - 1] if cvi else None,
            "E_star_pooled": pooled_velocity_error(pca, cvi),
            "KG": _f(sub["KG"]), "KG_velocity": _f(sub["KG_velocity"]),
        })
    an = aj.analyze(anim, n_components=10, n_velocity_components=5)
    comp = an.errors["compression"]
    quality = an.quality_report()  # issue 19: what a viewer of the defaults sees
    qr, qs = quality["random"], quality["steering"]
    span = np.ptp(anim.points.reshape(-1, 3), axis=0)
    centre = anim.points.reshape(-1, 3).mean(axis=0)
    return {
        "key": asset["key"], "label": asset["label"],
        "source": asset.get("path") or f"assetjump.testing.synthetic.{asset['synthetic']}()",
        "read_options": asset["read"],
        "frames": l, "points": anim.n_points, "frame_rate": anim.frame_rate,
        "clips": [[c.name, c.start, c.stop] for c in anim.clips],
        "rank": rank, "velocity_rank": vrank, "E_terms": rep["E_terms"],
        "E_star_terms": rep["E_star_terms"],
        # the engine's reading of eq. 13: per-vertex relative errors (it then also reports
        # the ratio-of-sums form as E_star_ratio) or one ratio of sums per frame
        "E_star_form": "per-vertex" if "E_star_ratio" in rep else "per-frame ratio",
        "E_star_zero_velocity_vertices": rep.get("E_star_zero_velocity_vertices"),
        "bbox_size": [float(x) for x in span],
        "centroid_distance": float(np.linalg.norm(centre)),
        "rows": rows,
        "quality": {
            "probe_frames": qr["frames"], "pops": qr["pops"], "stutter_s": qr["stutter_s"],
            "trap_s": qr["trap_s"], "coverage": qr["coverage"], "ghosting": qr["ghosting"],
            "steering": None if qs is None else {
                "pairs": qs["pairs"], "reached": qs["reached"], "p90_s": qs["p90_s"],
                "p90_excess_s": qs["p90_excess_s"]},
            "ok": quality["ok"], "failures": quality["failures"],
        },
        "dead_end_bridges": [[int(a), int(b)] for a, b, *_ in
                             an.diagnostics.get("dead_ends", {}).get("bridges", [])],
        "compression": {
            "c": an.n_components, "c_star": an.n_velocity_components,
            "total": comp["total"], "positions": comp["positions"],
            "velocities": comp["velocities"], "normals": comp["normals"],
            "raw_bytes": comp["raw_bytes"], "stored_bytes": comp["stored_bytes"],
            "formula": comp["formula"],
        },
    }


# ---------------------------------------------------------------------------- sweeps


def _steps(points: np.ndarray) -> np.ndarray:
    """Per output step ``t -> t+1`` the largest vertex displacement, float64 (n - 1,)."""
    p = np.asarray(points, np.float32)
    out = np.zeros(max(p.shape[0] - 1, 0))
    for lo in range(0, p.shape[0] - 1, 512):
        hi = min(p.shape[0], lo + 513)
        d = np.diff(p[lo:hi], axis=0)
        out[lo:lo + d.shape[0]] = np.sqrt(np.max(np.sum(d * d, axis=2), axis=1))
    return out


def _max_step(points: np.ndarray, segments: Iterable[tuple[int, int]] | None = None) -> float:
    """Largest per-frame vertex displacement ``max_t max_n |p_{t+1,n} - p_{t,n}|``."""
    p = np.asarray(points, np.float32)
    best = 0.0
    spans = segments if segments is not None else [(0, p.shape[0])]
    for a, b in spans:
        for lo in range(a, b - 1, 512):
            hi = min(b, lo + 513)
            d = np.diff(p[lo:hi], axis=0)
            if d.size:
                best = max(best, float(np.sqrt(np.max(np.sum(d * d, axis=2)))))
    return best


def sweep_row(anim, input_step: float, blend: int | str = SWEEP_BLEND,
              blend_mode: str = "crossfade", **options: Any) -> dict[str, Any]:
    """Analyse with ``options``, play SWEEP_FRAMES frames, measure the output."""
    import assetjump as aj

    an = aj.analyze(anim, n_components=10, n_velocity_components=5, **options)
    seq = aj.generate(an, n_frames=SWEEP_FRAMES, seed=SWEEP_SEED, blend=blend,
                      blend_mode=blend_mode)
    out = aj.reconstruct(an, seq, normals=False)
    tr = seq.transitions
    pairs = {(int(a), int(b)) for a, b in zip(tr["from"], tr["to"])}
    src = seq.source_frames
    steps = _steps(out.points)
    pop = float(steps.max()) / input_step if input_step > 0 and steps.size else None
    worst = int(np.argmax(steps)) if steps.size else 0
    # the jump whose blend (or cut) covers the largest output step, if any
    ends = tr["start"] + np.maximum(tr["blend"], 1).astype(np.int64)
    hit = (np.nonzero((tr["start"] <= worst + 1) & (worst + 1 <= ends))[0] if tr.size
           else np.zeros(0, np.int64))
    cause = None
    if len(hit):
        k = int(hit[-1])
        cause = {"from": int(tr["from"][k]), "to": int(tr["to"][k]),
                 "blend": int(tr["blend"][k])}
    shown = np.unique(src[src >= 0])
    return {
        **{k: float(v) for k, v in options.items()},
        "blend_setting": blend, "blend_mode": blend_mode,
        "sigma_value": float(an.options["sigma"]),
        "sigma_star_value": float(an.options["sigma_star"]),
        "jump_map_nnz": int(an.jump_map.nnz),
        "kept_frames": int(an.diagnostics["dead_ends"].get("kept_frames", an.n_frames)),
        "jumps": int(tr.size),
        "distinct_transitions": len(pairs),
        "mean_blend": float(tr["blend"].mean()) if tr.size else 0.0,
        "blend_fraction": float(np.mean(src < 0)),
        "frames_shown": int(shown.size),
        "highest_frame_shown": int(shown.max()) if shown.size else -1,
        "mean_jump_cost": float(tr["cost"].mean()) if tr.size else 0.0,
        "cuts": int(np.count_nonzero(tr["blend"] == 0)) if tr.size else 0,
        "pop": pop,
        "pop_jump": cause,
    }


def sweeps(anim, blends: bool = False) -> dict[str, Any]:
    """The sigma sweep (sigma = sigma*) and the q/q* sweep of one animation.

    With ``blends``, also the blend settings of :data:`BLENDS` at sigma = BLEND_SIGMA.
    """
    spans = [(c.start, c.stop) for c in anim.clip_ranges()]
    input_step = _max_step(anim.points, spans)
    sig = [sweep_row(anim, input_step, sigma=s, sigma_star=s) for s in SIGMAS]
    qs = [sweep_row(anim, input_step, q=q, q_star=qs) for q, qs in QS]
    out = {"frames": SWEEP_FRAMES, "seed": SWEEP_SEED, "blend": SWEEP_BLEND,
           "input_frames": anim.n_frames, "input_max_step": input_step,
           "sigma": sig, "q": qs}
    if blends:
        out["blend_sigma"] = BLEND_SIGMA
        out["blends"] = [sweep_row(anim, input_step, blend=b, blend_mode=m, sigma=BLEND_SIGMA,
                                   sigma_star=BLEND_SIGMA) for b, m in BLENDS]
    return out


# ---------------------------------------------------------------------------- timing


def timing_row(asset: dict[str, Any], repeat: int = 3) -> dict[str, Any]:
    import assetjump as aj
    from assetjump.analysis import eigenframes

    t_read, anim = _best(lambda: _load(asset), repeat)
    popts = eigenframes.PCAOptions(n_components=10, n_velocity_components=5)
    t_pca, _ = _best(lambda: eigenframes.eigenframes(
        anim.points, _segments(anim), normals=anim.normals, topology=anim.topology,
        options=popts), repeat)
    t_an, an = _best(lambda: aj.analyze(anim, n_components=10, n_velocity_components=5),
                     repeat)
    n, nr = 10_000, RECON_FRAMES
    t_gen, seq = _best(lambda: aj.generate(an, n_frames=n, seed=0), repeat)
    w = np.ascontiguousarray(seq.weights[:nr])
    t_pts, _ = _best(lambda: aj.reconstruct(an, w, normals=False), repeat)
    t_nrm, _ = _best(lambda: aj.reconstruct(an, w, normals=True), repeat)
    return {
        "key": asset["key"], "frames": anim.n_frames, "points": anim.n_points,
        "c": an.n_components, "c_star": an.n_velocity_components,
        "read_s": t_read, "pca_s": t_pca, "analysis_s": t_an,
        "generate_frames": n, "generate_s": t_gen,
        "reconstruct_frames": nr,
        "reconstruct_points_fps": nr / t_pts,
        "reconstruct_normals_fps": nr / t_nrm if an.normal_offsets is not None else None,
    }


# ---------------------------------------------------------------------------- figures


def _plot(args: list[str]) -> None:
    from assetjump.cli._main import main as cli

    code = cli(["plot", *args, "-q"])
    if code != 0:
        raise RuntimeError(f"assetjump plot {' '.join(args)} failed with exit code {code}")


def figures(anims: dict[str, Any], out_dir: Path) -> dict[str, str]:
    """Figure 2 and 3 equivalents via ``assetjump plot``, and the README's demo sheet."""
    import assetjump as aj
    from assetjump.testing.walker import walker

    out_dir.mkdir(parents=True, exist_ok=True)
    made: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key in ("fox_all", "fox_walk", "synthetic_skeleton"):
            if key not in anims:
                continue
            an = aj.analyze(anims[key], n_components=10, n_velocity_components=5)
            npz = Path(tmp) / f"{key}.npz"
            aj.write(an, npz)
            fig2 = out_dir / f"paper-fig2-{key}.png"
            _plot([str(npz), "-o", str(fig2)])
            made[f"fig2_{key}"] = fig2.name
            if key == "fox_all":
                fig3 = out_dir / f"paper-fig3-{key}.png"
                _plot([str(npz), "-o", str(fig3), "--generate", "600", "--seed", "0"])
                made[f"fig3_{key}"] = fig3.name
        # the paper's Figure 3 shows play at its chosen sigma: ours at the Survey clip's
        # stable sigma from the sweep
        if (DATA / SWEEP_PATH).is_file():
            survey = aj.read(DATA / SWEEP_PATH, clip="Survey")
            an = aj.analyze(survey, n_components=10, n_velocity_components=5,
                            sigma=FIG3_SIGMA, sigma_star=FIG3_SIGMA)
            npz = Path(tmp) / "fox_survey.npz"
            aj.write(an, npz)
            fig3 = out_dir / "paper-fig3-fox_survey.png"
            _plot([str(npz), "-o", str(fig3), "--generate", "600", "--seed", "0"])
            made["fig3_fox_survey"] = fig3.name
    an = aj.analyze(walker(), n_components=10, n_velocity_components=5)
    seq = aj.generate(an, n_frames=240, seed=7)
    sheet = out_dir / "demo-sheet.png"
    aj.contact_sheet(seq, sheet, count=8, size=128, columns=8)
    made["demo_sheet"] = sheet.name
    return made


# ---------------------------------------------------------------------------- driver


def compute(reduced: bool = False, out_dir: Path | None = None,
            timing: bool | None = None, figs: bool | None = None,
            log: Callable[[str], None] = lambda s: None) -> dict[str, Any]:
    """Every number of the document, JSON-able.

    Parameters
    ----------
    reduced : bool
        The CI subset: the real assets marked ``reduced`` and two settings of each sweep;
        no timing, no figures unless asked.
    out_dir : Path, optional
        Where figures go (default ``docs/``).
    """
    import assetjump as aj

    timing = (not reduced) if timing is None else timing
    figs = (not reduced) if figs is None else figs
    res: dict[str, Any] = {
        "generator": "benchmarks/paper.py" + (" --reduced" if reduced else ""),
        "assetjump_version": aj.__version__,
        "reduced": reduced,
        "components": list(COMPONENTS),
        "paper": {"table1": PAPER_TABLE, "compression": PAPER_COMPRESSION,
                  "sizes": {k: list(v) for k, v in PAPER_SIZES.items()}},
        "table1": {}, "skipped": {},
    }
    anims: dict[str, Any] = {}
    for asset in ASSETS:
        if reduced and not asset["reduced"]:
            continue
        try:
            anim = _load(asset)
        except FileNotFoundError as exc:
            res["skipped"][asset["key"]] = str(exc)
            continue
        anims[asset["key"]] = anim
        log(f"table 1: {asset['label']} ({anim.n_frames} frames x {anim.n_points} points)")
        res["table1"][asset["key"]] = table_row(asset, anim)
    import assetjump as aj

    res["sweeps"] = {}
    for key, label, read, in_ci in SWEEP_ASSETS:
        if reduced and not in_ci:
            continue
        if not (DATA / SWEEP_PATH).is_file():
            res["skipped"][f"sweeps.{key}"] = f"{DATA / SWEEP_PATH}: real asset missing"
            continue
        anim = aj.read(DATA / SWEEP_PATH, **read)
        log(f"sweeps: {label}")
        res["sweeps"][key] = {"label": label, "read_options": read,
                              **sweeps(anim, blends=not reduced and key == SWEEP_ASSETS[0][0])}
    if timing:
        res["timing"] = {
            "machine": {"python": platform.python_version(), "numpy": np.__version__,
                        "processor": platform.processor() or platform.machine(),
                        "cpus": os.cpu_count(), "cpu_model": _cpu_model(),
                        "load_average_before": _load_average()},
            "rows": [],
        }
        for asset in ASSETS:
            if asset["key"] in anims:
                log(f"timing: {asset['label']}")
                res["timing"]["rows"].append(timing_row(asset))
    if figs:
        log("figures")
        res["figures"] = figures(anims, out_dir or DOCS)
    return res


def _load_average() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# ---------------------------------------------------------------------------- checking


def compared_values(res: dict[str, Any]) -> dict[str, tuple[float, str]]:
    """Flat ``{path: (value, kind)}`` of the deterministic numbers (no timing)."""
    out: dict[str, tuple[float, str]] = {}
    for key, t in res.get("table1", {}).items():
        out[f"table1.{key}.frames"] = (t["frames"], "exact")
        out[f"table1.{key}.points"] = (t["points"], "exact")
        out[f"table1.{key}.rank"] = (t["rank"], "exact")
        for r in t["rows"]:
            for f in ("E", "E_mean", "E_star", "E_star_mean", "E_star_pooled", "KG"):
                if r.get(f) is not None:
                    out[f"table1.{key}.c{r['c']}.{f}"] = (r[f], "error")
        for f in ("positions", "velocities"):
            out[f"table1.{key}.compression.{f}"] = (t["compression"][f], "ratio")
        out[f"table1.{key}.compression.total"] = (t["compression"]["total"], "ratio_total")
    for key, sw in res.get("sweeps", {}).items():
        for name, rows in (("sigma", sw["sigma"]), ("q", sw["q"]),
                           ("blend", sw.get("blends", []))):
            for r in rows:
                if name == "blend":
                    tag = f"{key}.blend={r['blend_setting']},{r['blend_mode']}"
                elif name == "sigma":
                    tag = f"{key}.sigma={r['sigma']:g}"
                else:
                    tag = f"{key}.q={r['q']:g},q*={r['q_star']:g}"
                for f in ("distinct_transitions", "jumps", "frames_shown", "cuts"):
                    out[f"sweeps.{tag}.{f}"] = (r[f], "count")
                for f in ("mean_blend", "pop"):
                    if r.get(f) is not None:
                        out[f"sweeps.{tag}.{f}"] = (r[f], "stat")
                out[f"sweeps.{tag}.blend_fraction"] = (r["blend_fraction"], "fraction")
                out[f"sweeps.{tag}.jump_map_nnz"] = (r["jump_map_nnz"], "count")
    return out


#: kind -> (relative, absolute) tolerance. Errors and ratios are deterministic up to BLAS
#: rounding (the total compression ratio also counts the jump map's and loop table's bytes,
#: which move a little whenever pruning or the loop search changes); the random walk's
#: counts may shift a little when a probability's last bits move a draw across a bin edge,
#: so they get a looser band.
TOLERANCE = {"exact": (0.0, 0.0), "error": (2e-3, 1e-5), "ratio": (1e-6, 1e-9),
             "ratio_total": (0.02, 0.0),
             "count": (0.10, 2.0), "stat": (0.10, 0.05), "fraction": (0.0, 0.03)}


def check(res: dict[str, Any], reference: dict[str, Any]) -> list[str]:
    """Differences between ``res`` and ``reference`` beyond :data:`TOLERANCE`.

    Every value of ``res`` must exist in ``reference`` (a reduced run is a subset).
    """
    got, ref = compared_values(res), compared_values(reference)
    problems = []
    for name, (value, kind) in sorted(got.items()):
        if name not in ref:
            problems.append(f"{name}: {value!r} not in the reference table")
            continue
        want = ref[name][0]
        rel, ab = TOLERANCE[kind]
        if not math.isclose(float(value), float(want), rel_tol=rel, abs_tol=ab):
            problems.append(f"{name}: got {value!r}, reference {want!r} ({kind} tolerance)")
    return problems


# ---------------------------------------------------------------------------- Markdown


def _g(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) >= 1e5 or abs(x) < 1e-3:
        return f"{x:.{max(digits - 1, 1)}e}"
    return f"{x:.{digits}g}"


def _blend_summary(res: dict[str, Any]) -> str:
    for sw in res.get("sweeps", {}).values():
        rows = {(str(r["blend_setting"]), r["blend_mode"]): r for r in sw.get("blends", [])}
        a, b = rows.get(("auto", "crossfade")), rows.get(("auto", "freeze"))
        if a and b and a["pop"] is not None and b["pop"] is not None:
            return (f" (on {sw['label']} at sigma = {sw['blend_sigma']:g}: pop "
                    f"{a['pop']:.3g} with {a['cuts']} cuts in crossfade, {b['pop']:.3g} with "
                    f"{b['cuts']} in freeze, both `auto` length)")
    return ""


def _entries(sw: dict[str, Any]) -> str:
    by = {(r["q"], r["q_star"]): r["jump_map_nnz"] for r in sw["q"]}
    return " / ".join(str(by.get(k, "–")) for k in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))


def _cause(r: dict[str, Any]) -> str:
    c = r.get("pop_jump")
    if not c:
        return "natural play"
    return f"{c['from']} -> {c['to']} " + (f"(blend {c['blend']})" if c["blend"] else "(cut)")


def _instability(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Where the sigma sweep leaves the stable range (see POP_LIMIT, MIN_TRANSITIONS)."""
    low = [r["sigma"] for r in rows if r["distinct_transitions"] < MIN_TRANSITIONS]
    high = [r["sigma"] for r in rows if r["pop"] is not None and r["pop"] > POP_LIMIT]
    stable = [r["sigma"] for r in rows if r["sigma"] not in low and r["sigma"] not in high]
    return {"repeating_at_or_below": max(low) if low else None,
            "popping_from": min(high) if high else None,
            "stable": stable}


def render_markdown(res: dict[str, Any]) -> str:
    """The document, a pure function of the result table."""
    L: list[str] = []
    add = L.append
    add("# Reproducing the paper's results")
    add("")
    add("<!-- generated by benchmarks/paper.py from docs/paper-reproduction.json; "
        "do not edit by hand -->")
    add("")
    add("This document repeats the measurements of the seed paper (`../shared/seed/paper.txt`: "
        "PCA \"eigenframes\", a jump map from position and velocity coherence, random play) "
        "with assetjump on public assets. Its AVATAR (115 frames, 20,948 vertices) and "
        "SKELETON (190 frames, 12,427 vertices) are not public; we use the real assets in "
        "`../shared/data` and synthetic animations of the same two sizes "
        "(`assetjump.testing.synthetic.paper_avatar` / `paper_skeleton`: a waving sheet, "
        "so their *errors* say nothing about the paper's characters, only their *sizes* "
        "matter, for timing).")
    add("")
    add("Regenerate everything (a few minutes; writes this file, "
        "`docs/paper-reproduction.json` and the figures):")
    add("")
    add("```sh")
    add("python3 benchmarks/paper.py")
    add("python3 benchmarks/paper.py --reduced --check docs/paper-reproduction.json  "
        "# the CI subset, compared with the table")
    add("```")
    add("")
    add("`tests/test_paper.py` runs the reduced setting in CI and fails when its numbers "
        "leave the tolerance band of `docs/paper-reproduction.json`, or when this document "
        "no longer matches the table.")
    add("")
    if res.get("skipped"):
        add("Skipped (asset missing): " + ", ".join(sorted(res["skipped"])) + ".")
        add("")

    # --- Table 1
    add("## Table 1: reconstruction errors E(c), E*(c)")
    add("")
    add("Definitions (eq. 12-13, frames `0..l-1`, `~` the reconstruction from the mean plus "
        "`c` eigenframes):")
    add("")
    forms = {t.get("E_star_form", "per-frame ratio") for t in res["table1"].values()}
    per_vertex = forms == {"per-vertex"}
    add("```")
    add("E(c)   = sum_{i=1}^{l-2} sum_n |p_in - p~_in|^2 / sum_n |p_in|^2")
    if per_vertex:
        add("E*(c*) = sum_{i=1}^{l-2} (1/N) sum_n |v_in - v~_in|^2 / |v_in|^2    "
            "(vertices with v_in = 0 left out)")
    else:
        add("E*(c*) = sum_{i=1}^{l-2} sum_n |v_in - v~_in|^2 / sum_n |v_in|^2")
    add("E* pooled = sum_{i=1}^{l-2} sum_n |v_in - v~_in|^2 / sum_{i=1}^{l-2} sum_n |v_in|^2")
    add("KG     = 100 * ||A - A~|| / ||A - E(A)||    (E(A): every vertex replaced by its "
        "frame's centroid)")
    add("```")
    add("")
    add("E and E* are **sums over frames**, as the paper defines them (that is why its E* "
        "exceeds 100); *E mean* and *E\\* mean* divide by the number of frames summed. "
        "The first and last frame are left out like the paper's `i = 1..l-1` over its "
        "frames `0..l`. "
        + ("E* is eq. 13 as printed, \"a relative velocity error per vertex\": the mean "
           "over the vertices of each vertex's relative squared velocity error, so a vertex "
           "that barely moves in a frame weighs as much as one that moves fast. A vertex "
           "whose speed is within 16 float32 rounding steps of the asset's extent does not "
           "move and is left out, like a zero speed (at exact zero, rounding jitter of "
           "skinned or held parts gave E* up to 1e11 on MorphStressTest and 1e19 on Matt). "
           if per_vertex else
           "E* is read like eq. 12, each frame's ratio of summed squared errors to summed "
           "squared velocities (eq. 13's 1/N and per-vertex denominator are not applied). ")
        + "Here `c* = c` in every row. "
        "`c` is capped at `l - 1`, and counts above the data's rank use the rank "
        "(column *c used*; a rank-2 morph animation is reconstructed exactly by 2 "
        "components). *E\\* pooled* is not in the paper: one ratio of totals over all "
        "summed frames, which nearly still frames or vertices cannot blow up.")
    add("")
    add("The paper's Table 1 (its column of component counts was lost in the text "
        "extraction; the four rows are in the paper's order, c unknown):")
    add("")
    add("| row | AVATAR E | AVATAR E* | SKELETON E | SKELETON E* |")
    add("|---|---|---|---|---|")
    pt = res["paper"]["table1"]
    for i in range(4):
        add(f"| {i + 1} | {pt['avatar']['E'][i]} | {pt['avatar']['E_star'][i]} | "
            f"{pt['skeleton']['E'][i]} | {pt['skeleton']['E_star'][i]} |")
    add("")
    add("Per frame, the paper's AVATAR rows are E/113 = "
        + ", ".join(_g(x / 113, 3) for x in pt["avatar"]["E"])
        + " and E*/113 = " + ", ".join(_g(x / 113, 3) for x in pt["avatar"]["E_star"])
        + "; SKELETON E/188 = " + ", ".join(_g(x / 188, 3) for x in pt["skeleton"]["E"])
        + ", E*/188 = " + ", ".join(_g(x / 188, 3) for x in pt["skeleton"]["E_star"]) + ".")
    add("")
    add("At a glance, beside the paper: the paper's four rows in their order (their c is "
        "unknown), ours at c = 1, 2, 5, 10 (fewer columns when the asset has fewer frames; "
        "values at or above an asset's rank are exact up to rounding). Sums over frames, "
        "as defined above.")
    add("")
    add("| animation | frames | E, 4 rows | E*, 4 rows | E* pooled, 4 rows |")
    add("|---|---|---|---|---|")
    for k, name in (("avatar", "paper AVATAR"), ("skeleton", "paper SKELETON")):
        add(f"| {name} | {PAPER_SIZES[k][0]} | "
            + " / ".join(str(x) for x in pt[k]["E"]) + " | "
            + " / ".join(str(x) for x in pt[k]["E_star"]) + " | – |")
    for t in res["table1"].values():
        rows4 = [r for r in t["rows"] if r["c"] in (1, 2, 5, 10)]
        add(f"| {t['label']} | {t['frames']} | "
            + " / ".join(_g(r["E"], 3) for r in rows4) + " | "
            + " / ".join(_g(r["E_star"], 3) for r in rows4) + " | "
            + " / ".join(_g(r["E_star_pooled"], 3) for r in rows4) + " |")
    add("")
    add("Motion quality of each asset under the default options (the analysis at c = 10, "
        "c* = 5; `Analysis.quality_report()`: random play of 10x the input, seed 0; "
        "steering: every ordered clip pair, 10 s window; targets pops <= 1.25, stutter "
        "<= 0.5 s, trap <= 1 s, coverage >= 95% for one clip, ghosting (two moving streams) "
        "<= 0.5%, every pair reached with the 90th percentile at most 1 s over the shortest "
        "path plus the blend):")
    add("")
    add("| animation | probe frames | pops | stutter | trap | coverage | ghosting | steering | "
        "targets not met |")
    add("|---|---|---|---|---|---|---|---|---|")
    for t in res["table1"].values():
        q = t.get("quality")
        if not q:
            continue
        st = q["steering"]
        steer = ("–" if st is None else f"{st['reached']}/{st['pairs']}, p90 "
                 f"{_g(st['p90_s'], 3)} s (+{_g(st['p90_excess_s'], 2)} s)")
        add(f"| {t['label']} | {q['probe_frames']} | {_g(q['pops'], 3)} | "
            f"{_g(q['stutter_s'], 3)} s | "
            + ("–" if q.get("trap_s") is None else f"{_g(q['trap_s'], 3)} s")
            + f" | {q['coverage'] * 100:.1f}% | "
            f"{q['ghosting'] * 100:.2f}% | {steer} | "
            + ("none" if q["ok"] else "; ".join(q["failures"])) + " |")
    add("")
    add("Ours in full:")
    add("")
    for t in res["table1"].values():
        clips = ", ".join(f"{n} [{a}, {b})" for n, a, b in t["clips"]) or "none"
        add(f"### {t['label']}")
        add("")
        add(f"`{t['source']}`" + (f" read with `{t['read_options']}`" if t["read_options"]
                                  else "")
            + f": {t['frames']} frames at {t['frame_rate']:g} fps, {t['points']} points, "
            f"clips {clips}; position rank {t['rank']}, velocity rank {t['velocity_rank']}; "
            f"{t['E_terms']} frames summed in E ({t['E_star_terms']} in E*); bounding box "
            f"{' x '.join(_g(x, 3) for x in t['bbox_size'])}, centroid "
            f"{_g(t['centroid_distance'], 3)} from the origin.")
        add("")
        add("| c | c used | E(c) | E mean | E*(c) | E* mean | E* pooled | KG | KG velocity |")
        add("|---|---|---|---|---|---|---|---|---|")
        for r in t["rows"]:
            add(f"| {r['c']} | {r['c_used']} | {_g(r['E'])} | {_g(r['E_mean'])} | "
                f"{_g(r['E_star'])} | {_g(r['E_star_mean'])} | {_g(r['E_star_pooled'])} | "
                f"{_g(r['KG'])} | {_g(r['KG_velocity'])} |")
        add("")

    # --- compression
    add("## Compression at c = 10")
    add("")
    add("The paper: \"with c = 10 components compression ratios from 1:15 (9.2MB) for the "
        "avatar and 1:13 (5.6 MB) for the skeleton are achievable\". Ours is raw float32 "
        "bytes over stored float32 bytes of the analysis made with `c = 10`, `c* = 5` (the "
        "paper's recommended counts; fewer when the rank is lower): positions, normals "
        "(when the asset has them) and velocities, plus the jump map and loop table. "
        "*positions only* is the ratio for the position stream alone "
        "(`l*3N / ((c+1)*3N + l*c)`), the closest to the paper's unstated accounting.")
    add("")
    add("| asset | c | c* | total | positions only | velocities only | raw bytes | "
        "stored bytes |")
    add("|---|---|---|---|---|---|---|---|")
    for t in res["table1"].values():
        cm = t["compression"]
        add(f"| {t['label']} | {cm['c']} | {cm['c_star']} | 1:{cm['total']:.2f} | "
            f"1:{cm['positions']:.2f} | 1:{cm['velocities']:.2f} | {cm['raw_bytes']:,} | "
            f"{cm['stored_bytes']:,} |")
    add("")
    add("Formulas, with each asset's values:")
    add("")
    for t in res["table1"].values():
        add(f"- {t['label']}: `{t['compression']['formula']}`")
    add("")
    av, sk = PAPER_SIZES["avatar"], PAPER_SIZES["skeleton"]
    add("Reading the paper's sizes (MB taken as MiB): 9.2 MB is "
        f"{9.2 * 2**20 / (av[1] * 12):.1f} AVATAR frames of float32 xyz (3N x 4 bytes) and "
        f"5.6 MB is {5.6 * 2**20 / (sk[1] * 12):.1f} SKELETON frames. If these are the "
        "*stored* sizes, they hold about 38-39 vectors of 3N floats each (more than the "
        "11 + 11 + 6 = 28 that c = 10 positions and normals plus c* = 5 velocities need), and "
        f"the inputs would be 15 x 9.2 MB = {15 * 9.2 * 2**20 / (av[0] * av[1] * 12):.1f} x "
        f"(l x 3N x 4 bytes) for the AVATAR but 13 x 5.6 MB = "
        f"{13 * 5.6 * 2**20 / (sk[0] * sk[1] * 12):.1f} x for the SKELETON. If they are the "
        "*input* sizes, 9.2 MB matches l x N x 4 bytes for the AVATAR "
        f"({av[0] * av[1] * 4 / 2**20:.2f} MiB, one float per vertex and frame) but not for "
        f"the SKELETON ({sk[0] * sk[1] * 4 / 2**20:.2f} MiB, not 5.6). No single accounting "
        "(positions, with normals, float32 or float64, stored or input) fits both assets, so "
        "the paper's figures cannot be recomputed; we print our formula instead.")
    add("")

    # --- figures
    figsd = res.get("figures", {})
    add("## Figures 2 and 3")
    add("")
    add("Drawn by `assetjump plot ANALYSIS -o FIG.png` (Figure 2: the difference matrix D, "
        "the velocity term P*, the final pruned jump map and the E(c)/E*(c) curves) and "
        "`assetjump plot ANALYSIS -o FIG.png --generate 600 --seed 0` (Figure 3: the frame "
        "of the input shown at every output frame), from analyses with c = 10, c* = 5 and "
        "default options (sigma = 0.1 x the mean distance, q = q* = 0).")
    add("")
    for k, title in (("fig2_fox_all", "Figure 2, Fox (all clips)"),
                     ("fig2_fox_walk", "Figure 2, Fox (Walk clip)"),
                     ("fig2_synthetic_skeleton", "Figure 2, synthetic SKELETON size"),
                     ("fig3_fox_all", "Figure 3, Fox (all clips), 600 frames of random play"),
                     ("fig3_fox_survey", f"Figure 3, Fox (Survey clip), sigma = {FIG3_SIGMA:g} "
                      "(relative), 600 frames of random play")):
        if k in figsd:
            add(f"![{title}]({figsd[k]})")
            add("")
            add(f"*{title}.*")
            add("")
    row = next((r for r in res.get("sweeps", {}).get("fox_survey", {}).get("sigma", [])
                if r["sigma"] == FIG3_SIGMA), None)
    if "fig3_fox_survey" in figsd and row:
        add(f"The paper's Figure 3 shows varied play at its chosen sigma. On the Survey clip, "
            f"even at sigma = {FIG3_SIGMA:g}, inside the stable window of the sweep below, "
            "play mostly runs the clip from start to end and jumps back near its end "
            f"({row['distinct_transitions']} distinct jumps in {row['jumps']} over "
            f"{SWEEP_FRAMES} frames): apart from its loop point the clip has few poses that "
            "look alike. The three-clip Fox (default sigma) jumps far more often, inside "
            "Survey.")
        add("")
    if not figsd:
        add("(not rendered in this run)")
        add("")

    # --- sweeps
    sweeps_ = res.get("sweeps", {})
    if sweeps_:
        first = next(iter(sweeps_.values()))
        add("## Sigma and q/q* sweeps on the Fox")
        add("")
        add("For each setting: analyse (c = 10, c* = 5, other options default), generate "
            f"{first['frames']} frames of random play (seed {first['seed']}, blend "
            f"`{first['blend']}`: the paper's variable length b = ||A~_i - A~_j|| / s of "
            "2.3.1, crossfade), reconstruct, measure. "
            "*entries* = transitions kept in the pruned jump map; *jumps* = jumps taken; "
            "*distinct* = distinct (from, to) jumps used; *blend* = mean blend length of "
            "the jumps in frames; *in blends* = fraction of output frames inside a blend; "
            "*shown* = distinct input frames shown, *highest* the highest of them; "
            "*cuts* = jumps played without a blend; "
            "*cost* = mean jump cost `-log(P^ before normalisation)`; *pop* = largest "
            "per-frame vertex displacement in the output divided by the input's largest "
            "(within clips), *largest step at* the jump whose blend or cut holds it. "
            "sigma is relative (the same multiple of the mean non-zero distance for D and "
            "D*); *sigma abs* / *sigma\\* abs* are the resolved values.")
        add("")
        add("Two inputs: the Survey clip alone (the Fox looking around on the spot) and all "
            "three clips. The clips have no root motion (the centroid stays put), but in "
            "Walk and Run the legs swing fast, up to ~16 units per frame against ~2-3 in "
            "Survey; the three-clip pop is relative to that larger step, so play that stays "
            "in Survey has a pop far below 1.")
        add("")
        for sw in sweeps_.values():
            add(f"### {sw['label']}")
            add("")
            add(f"{sw['input_frames']} input frames; the input's largest per-frame "
                f"displacement is {_g(sw['input_max_step'])} units.")
            add("")
            add("| sigma (rel.) | sigma abs | sigma* abs | entries | jumps | distinct | "
                "blend | cuts | in blends | shown | highest | cost | pop | largest step at |")
            add("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
            for r in sw["sigma"]:
                add(f"| {r['sigma']:g} | {_g(r['sigma_value'])} | "
                    f"{_g(r['sigma_star_value'])} | {r['jump_map_nnz']} | {r['jumps']} | "
                    f"{r['distinct_transitions']} | {r['mean_blend']:.2f} | {r['cuts']} | "
                    f"{r['blend_fraction']:.3f} | {r['frames_shown']} | "
                    f"{r['highest_frame_shown']} | {_g(r['mean_jump_cost'], 3)} | "
                    f"{_g(r['pop'], 3)} | {_cause(r)} |")
            add("")
            ins = _instability(sw["sigma"])
            parts = []
            if ins["repeating_at_or_below"] is not None:
                parts.append(f"at sigma <= {ins['repeating_at_or_below']:g} fewer than "
                             f"{MIN_TRANSITIONS} distinct jumps are used in {sw['frames']} "
                             "frames (the walk repeats the same few loops)")
            if ins["popping_from"] is not None:
                parts.append(f"from sigma = {ins['popping_from']:g} on, pop exceeds "
                             f"{POP_LIMIT:g} (a jump moves vertices more than {POP_LIMIT:g}x "
                             "as far in one frame as the input ever does)")
            stable = ", ".join(f"{s:g}" for s in ins["stable"]) or "none"
            add("Where instability begins (thresholds: pop > "
                f"{POP_LIMIT:g}, fewer than {MIN_TRANSITIONS} distinct jumps): "
                + ("; ".join(parts) if parts else "no setting crosses either threshold")
                + f". Settings inside both limits: {stable}.")
            add("")
            add("| q | q* | weighs (eq. 8) | entries | jumps | distinct | blend | cuts | "
                "in blends | shown | highest | cost | pop | largest step at |")
            add("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
            for r in sw["q"]:
                if r["q"] == 1 and r["q_star"] == 0:
                    emph = "velocity only"
                elif r["q"] == 0 and r["q_star"] == 1:
                    emph = "position only"
                elif r["q"] == 0 and r["q_star"] == 0:
                    emph = "both (eq. 7)"
                else:
                    emph = "both, with floors"
                add(f"| {r['q']:g} | {r['q_star']:g} | {emph} | {r['jump_map_nnz']} | "
                    f"{r['jumps']} | {r['distinct_transitions']} | {r['mean_blend']:.2f} | "
                    f"{r['cuts']} | {r['blend_fraction']:.3f} | {r['frames_shown']} | "
                    f"{r['highest_frame_shown']} | {_g(r['mean_jump_cost'], 3)} | "
                    f"{_g(r['pop'], 3)} | {_cause(r)} |")
            add("")
            if sw.get("blends"):
                add(f"Blending at sigma = {sw['blend_sigma']:g}, where the jumps pop (the "
                    "paper uses a constant b = 3 with linear interpolation of the weights, "
                    "our `freeze` mode; `crossfade` blends the two advancing streams; "
                    "`auto` is the variable length of 2.3.1, at most 10 frames):")
                add("")
                add("| blend | mode | jumps | distinct | blend mean | cuts | in blends | "
                    "shown | pop | largest step at |")
                add("|---|---|---|---|---|---|---|---|---|---|")
                for r in sw["blends"]:
                    add(f"| {r['blend_setting']} | {r['blend_mode']} | {r['jumps']} | "
                        f"{r['distinct_transitions']} | {r['mean_blend']:.2f} | {r['cuts']} | "
                        f"{r['blend_fraction']:.3f} | {r['frames_shown']} | "
                        f"{_g(r['pop'], 3)} | {_cause(r)} |")
                add("")
        add("The paper reports the same shape for sigma (\"if sigma is too low or too high, "
            "instability occurs and only a specific range results in proper new "
            "animations\"), at sigma = 0.05 (AVATAR) and 0.30 (SKELETON) in its own, "
            "unstated, absolute units.")
        add("")
        add("Eq. 8 is `P^ = [q + (1-q) P][q* + (1-q*) P*]`: q = 1 makes the position factor "
            "1, so **q = 1, q\\* = 0 weighs velocities only** and q = 0, q\\* = 1 "
            "positions only. The paper's prose in 3.3 says the opposite (\"velocity q = 0.0, "
            "q* = 1.0 or position q = 1.0, q* = 0.0\"); we follow the equation and label "
            "each row by what it actually weighs. A floor q > 0 (or q* > 0) keeps every "
            "transition's factor at least q, so the per-row probabilities flatten and more "
            "transitions survive pruning. The paper remarks that one criterion alone finds "
            "good transitions within fewer input frames, while both together restrict "
            "valid transitions. Jump-map entries kept here (both / velocity only / "
            "position only): "
            + "; ".join(f"{sw['label']} {_entries(sw)}" for sw in sweeps_.values())
            + ".")
        add("")

    # --- timing
    tm = res.get("timing")
    if tm:
        m = tm["machine"]
        add("## Timing on this machine")
        add("")
        load = m.get("load_average_before")
        add(f"Machine: {m['cpu_model']}, {m['cpus']} logical CPUs, Python {m['python']}, "
            f"numpy {m['numpy']}"
            + (f", 1-minute load average {load:.1f} when timing started (shared with other "
               "jobs, so these are pessimistic)" if load is not None else "")
            + f". Best of 3 runs. The paper: \"the complete reconstruction "
            "and evaluation can be done at interactive to real-time frame rates on consumer "
            "hardware\" (Windows 2000, 1.5 GHz Athlon). *load* is `aj.read` (skinning "
            "included) or, for the synthetic rows, generating the animation; PCA is the "
            "eigenframe stage alone (position and velocity PCA, normal offsets); analysis "
            "the whole `aj.analyze` with c = 10, c* = 5; generation 10,000 frames of random "
            "play; reconstruction `aj.reconstruct` of the first "
            f"{tm['rows'][0]['reconstruct_frames'] if tm['rows'] else RECON_FRAMES:,} of "
            "them (positions only, and with the fitted normals, renormalised).")
        add("")
        add("| asset | frames | points | c | load (s) | PCA (s) | analysis (s) | "
            "generate 10k frames (s) | reconstruct fps | with normals fps |")
        add("|---|---|---|---|---|---|---|---|---|---|")
        labels = {k["key"]: k["label"] for k in ASSETS}
        for r in tm["rows"]:
            add(f"| {labels.get(r['key'], r['key'])} | {r['frames']} | {r['points']} | "
                f"{r['c']} | {r['read_s']:.3f} | {r['pca_s']:.3f} | {r['analysis_s']:.3f} | "
                f"{r['generate_s']:.4f} | {r['reconstruct_points_fps']:,.0f} | "
                + (f"{r['reconstruct_normals_fps']:,.0f}" if r["reconstruct_normals_fps"]
                   else "–") + " |")
        add("")
        rows_ = tm["rows"]
        fps = [r["reconstruct_normals_fps"] or r["reconstruct_points_fps"] for r in rows_]
        ana = [r["analysis_s"] for r in rows_]
        add("Reconstruction is one matrix product per frame (`[w, 1] @ [F; F0]`, "
            "(c+1) x 3N multiply-adds, plus the same for normals and their renormalisation). "
            f"The slowest row still reconstructs {min(fps):,.0f} frames per second with "
            "normals, far above real time (30-60 fps), so the paper's claim holds by a wide "
            f"margin on today's hardware; the whole analysis takes {min(ana):.2f}-"
            f"{max(ana):.2f} s per asset, and generating a path is negligible (random play "
            "is one table lookup per jump). *load* of a skinned asset includes skinning "
            "every frame.")
        add("")

    # --- discussion
    add("## Where our numbers differ from the paper's, and why")
    add("")
    t1 = res["table1"]
    real = [t for k, t in t1.items() if not k.startswith("synthetic")]
    ranks = "; ".join(f"{t['label']}: {t['rank']}" for t in real)
    synth = sorted({t["rank"] for k, t in t1.items() if k.startswith("synthetic")})
    add("- **Different data.** The paper's AVATAR and SKELETON are not public. Our real "
        + (f"assets are smaller ({min(t['points'] for t in real):,}-"
           f"{max(t['points'] for t in real):,} points against 12-21 thousand) "
           if real else "assets are smaller ")
        + "and low-rank: a morph-target animation has rank at most its target count, a "
        "linear-blend-skinned one at most 12 per bone (each point is linear in the 3 x 4 "
        f"bone matrices). Position ranks found (asked for at most min(20, l - 1)): {ranks}. "
        "Once c reaches "
        "the rank the reconstruction is exact and E drops to rounding noise, which the "
        "paper's table never shows (its smallest E is 0.99). The synthetic paper-size "
        "animations are a waving sheet of rank "
        + "/".join(str(r) for r in synth) + ", useful only for sizes and timing.")
    add("- **E sums over frames.** E and E* are sums of per-frame relative errors (so they "
        "grow with l), which is why the paper's E* passes 100. We report them exactly so, "
        "with the per-frame means beside them; compare means across assets of different "
        "lengths. E is also not translation invariant: its denominator is `|p_i|^2` in world "
        "coordinates, so the same motion placed further from the origin has a smaller E "
        "(RiggedSimple USDZ sits ~" + (_g(res['table1']['rigged_usdz']['centroid_distance'], 2)
                                        if "rigged_usdz" in res["table1"] else "?")
        + " units off the origin). The KG error removes each frame's centroid and is the "
        "fairer comparison across assets.")
    ms = res["table1"].get("morph_stress")
    what, whats = ("vertex", "vertices") if per_vertex else ("frame", "frames")
    add(f"- **E* of nearly still {whats}.** A {what} whose velocity is almost zero has a "
        "tiny denominator in eq. 13, and its relative error can be enormous"
        + (f": MorphStressTest's E*(1) is "
           f"{_g(ms['rows'][0]['E_star'], 3)} while the pooled error is "
           f"{_g(ms['rows'][0]['E_star_pooled'], 3)}; even at full rank, where positions "
           f"are exact (E = {_g(ms['rows'][-1]['E'], 2)}), float32 rounding noise divided "
           f"by the near-zero velocities of almost-still {whats} leaves E* = "
           f"{_g(ms['rows'][-1]['E_star'], 3)}" if ms else "")
        + (". The same happens on the skinned assets, where some vertices are nearly "
           "still in some frames while others move: compare the Fox's E* with its pooled "
           "error" if per_vertex else "")
        + ". The pooled column is the robust number to compare; the paper's values "
        "(E* between 26 and 189) suggest its data had no such vertices.")
    nonmono = [t["label"] for t in res["table1"].values()
                if any(b["E_star"] is not None and a["E_star"] is not None
                       and b["E_star"] > a["E_star"] * (1 + 1e-9)
                       for a, b in zip(t["rows"], t["rows"][1:]))]
    add("- **The lost c column.** The paper's four rows have no component counts; we "
        "cannot say which of our rows they correspond to. In both tables E falls with c "
        "(it must: every frame's residual shrinks as the subspace grows) and E* stays far "
        "above E (differencing amplifies the small, high-frequency components that a few "
        "eigenframes leave out). "
        + (("Our E* is not monotone in c for "
            + ", ".join(nonmono) + ": a per-vertex relative error can grow when a "
            "component is added, because PCA minimises the total squared error, not each "
            "vertex's relative one.") if nonmono else "Our E* falls with c too."))
    fw = res["table1"].get("fox_walk")
    add("- **Compression accounting is unstated.** The paper's ratios and MB figures cannot "
        "be reconciled with one accounting (see above). We print our formula beside every "
        "ratio. Compression needs l much larger than c: "
        + (f"for the Fox's Walk clip ({fw['frames']} frames) c = 10 is more than half the "
           f"frame count, and the basis is nearly as large as the input (1:"
           f"{fw['compression']['total']:.2f})" if fw else "a short clip gains little")
        + "; low-rank morph animations compress far better than 1:15 because c is capped "
        "at their rank.")
    add("- **q and q* are inverted in the prose.** Eq. 8 makes q = 1 ignore positions; the "
        "text of 3.3 calls q = 0, q* = 1 \"velocity\". We follow the equation and label the "
        "q sweep by what each setting actually weighs.")
    add("- **Sigma has units.** The paper's 0.05 and 0.30 are absolute values for its own "
        "data scale. Our sigma is relative to the mean non-zero distance (the absolute "
        "value is printed); the stable range in the sweep is therefore comparable across "
        "assets, the paper's numbers are not.")
    add("- **Velocities at the ends.** The paper sets v = 0 at the first and last frame; "
        "we use one-sided differences (option `velocity_ends=\"zero\"` restores the "
        "paper's choice), at every clip's ends. Eq. 13 sums over interior frames only, "
        "but the end frames still enter the velocity PCA, so the paper's zero ends would "
        "shift E* a little.")
    add("- **Pops come from cuts into clip ends.** At large sigma the largest output step is "
        "a jump into the last frame of a clip played as a cut (*largest step at* in the "
        "sweeps): the crossfade blends over the frames *after* the jump target, and a "
        "clip's last frame has none, so the blend is clamped to 0 there. Jumps "
        "into the last few frames of a clip cannot be blended in crossfade mode; "
        "`blend_mode=\"freeze\"` (the paper's interpolation) can"
        + _blend_summary(res) + "; a smaller sigma prunes such jumps away.")
    fa = res.get("sweeps", {}).get("fox_all")
    if fa:
        leave = [r["sigma"] for r in fa["sigma"] if r["highest_frame_shown"] >= 103]
        add("- **Clips the walk never reaches.** With the three Fox clips, random play "
            "starting in Survey (frames 0-102) stays in Survey "
            + (f"for every sigma below {min(leave):g}" if leave else "at every sigma tested")
            + " (*highest* in the sweep): Survey's standing poses are far from the "
            "walking and running poses. The dead-end stage does add bridges so that every "
            "clip can reach every clip ("
            + (", ".join(f"{a} -> {b}" for a, b in
                         res["table1"].get("fox_all", {}).get("dead_end_bridges", []))
               or "none recorded")
            + " at the default sigma), but they are expensive, so random play rarely "
            "takes them. Steering (`schedule=`) is the way to reach the other clips.")
    add("- **Fox frame rates.** The Fox's Walk clip alone is read at its key rate "
        "(24 fps, 18 frames); the three clips together are resampled on one 30 fps grid "
        "(Walk has 22 frames there), because their keys do not share one grid.")
    add("")
    return "\n".join(L) + "\n"


# ---------------------------------------------------------------------------- CLI


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reduced", action="store_true",
                   help="CI subset: fewer assets and sweep settings, no timing or figures")
    p.add_argument("--json", type=Path,
                   help="write the result table here (default docs/paper-reproduction.json "
                        "for a full run, nothing for --reduced)")
    p.add_argument("--markdown", type=Path,
                   help="write the document here (default docs/paper-reproduction.md for a "
                        "full run, nothing for --reduced)")
    p.add_argument("--check", type=Path, metavar="REFERENCE_JSON",
                   help="compare the numbers with a committed table; exit 1 on a difference")
    p.add_argument("--figures", action=argparse.BooleanOptionalAction, default=None,
                   help="render the figures into --out-dir (default: full run only)")
    p.add_argument("--timing", action=argparse.BooleanOptionalAction, default=None,
                   help="time the stages (default: full run only)")
    p.add_argument("--out-dir", type=Path, default=DOCS, help="figure directory")
    p.add_argument("--render-only", type=Path, metavar="TABLE_JSON",
                   help="only re-render the document from an existing table (no measuring)")
    args = p.parse_args(argv)
    if args.render_only:
        md = args.markdown or DOCS / "paper-reproduction.md"
        md.write_text(render_markdown(json.loads(args.render_only.read_text())))
        print(f"wrote {md}", file=sys.stderr)
        return 0

    t0 = time.perf_counter()
    res = compute(reduced=args.reduced, out_dir=args.out_dir, timing=args.timing,
                  figs=args.figures, log=lambda s: print(s, file=sys.stderr, flush=True))
    json_path = args.json or (None if args.reduced else DOCS / "paper-reproduction.json")
    md_path = args.markdown or (None if args.reduced else DOCS / "paper-reproduction.md")
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {json_path}", file=sys.stderr)
    if md_path:
        md_path.write_text(render_markdown(res))
        print(f"wrote {md_path}", file=sys.stderr)
    print(f"done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.check:
        problems = check(res, json.loads(args.check.read_text()))
        for line in problems:
            print(line)
        print(f"{len(compared_values(res))} values compared with {args.check}: "
              f"{len(problems)} outside tolerance")
        return 1 if problems else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
