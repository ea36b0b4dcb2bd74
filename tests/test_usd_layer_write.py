"""USD writes over a source: deterministic bytes, and the layer authored at the Sdf level
holds what USD's schema calls would author (the parts' overrides, blend shapes, samples)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import assetjump.formats.usd  # noqa: F401  (registers the schema before stages open)

ROOT = Path(__file__).resolve().parents[1]


def _source(path: Path, n_parts: int, n_points: int, n_frames: int) -> Path:
    """Time-sampled parts under one Xform, written as a usdc (the benchmark's fixture)."""
    from test_usd_read_composed import _mesh, _new

    stage = _new(path, 0, n_frames - 1)
    for k in range(n_parts):
        _mesh(stage, f"/Asset/Part{k:02d}", n_points // n_parts, range(n_frames), k)
    stage.GetRootLayer().Save()
    return path


_WRITE = """
import sys
import assetjump as aj
an = aj.analyze(aj.read(sys.argv[1]), n_components=3, n_velocity_components=2)
aj.write(an, sys.argv[2])
aj.write(aj.generate(an, n_frames=20, seed=1), sys.argv[3])
"""


def test_layers_over_a_usdc_source_are_the_same_bytes_in_every_process(tmp_path: Path
                                                                        ) -> None:
    # a usdc source lists its layer metadata in a different order in every process; the
    # layer copies it in sorted order
    from pxr import Sdf, UsdGeom

    src = _source(tmp_path / "src.usdc", 3, 60, 12)
    layer = Sdf.Layer.FindOrOpen(str(src))
    layer.documentation, layer.comment = "three parts", "for a test"
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 0.01)
    layer.Save()
    assert len(set(layer.pseudoRoot.ListInfoKeys()) - {"timeCodesPerSecond", "startTimeCode",
                                                       "endTimeCode"}) == 5
    outs = []
    for run in range(3):
        an, seq = tmp_path / f"an{run}.usdc", tmp_path / f"seq{run}.usdc"
        subprocess.run([sys.executable, "-c", _WRITE, str(src), str(an), str(seq)],
                       check=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
        outs.append((an.read_bytes(), seq.read_bytes()))
    assert outs[0] == outs[1] == outs[2]
