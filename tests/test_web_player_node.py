"""createPlayer on a stand-in mesh in Node (tests/js/player.test.mjs, node:test)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

import assetjump as aj
from assetjump.testing import synthetic

JS = Path(__file__).parent / "js"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(NODE is None, reason="needs node (Node.js 18+)")


def test_player_in_node(tmp_path):
    an = aj.analyze(synthetic.multi_clip(n_points=300, seed=2), n_components=6,
                    n_velocity_components=3)
    path = aj.write(an, tmp_path / "multi.jump.glb")
    proc = subprocess.run([NODE, "--test", str(JS / "player.test.mjs")], capture_output=True,
                          text=True, timeout=300, check=False,
                          env={**os.environ, "ASSETJUMP_TEST_GLB": str(path)})
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert "# fail 0" in proc.stdout and "# pass 12" in proc.stdout, proc.stdout[-2000:]
