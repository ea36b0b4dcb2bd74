"""Format registry: built-ins as data, entry-point plugins (working and broken), facade."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import assetjump as aj
from assetjump.cli import main
from assetjump.errors import PluginLoadError, ReadError, UnknownFormatError, WriteError
from assetjump.formats import _registry
from assetjump.testing import wave


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    """A fake installed distribution with two assetjump.formats entry points."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "ajfake.py").write_text(textwrap.dedent('''
        import numpy as np
        from assetjump import Animation
        SUFFIXES = (".fake",)
        DESCRIPTION = "test plugin: one triangle rising by the number in the file"
        def read(path, **options):
            with open(path) as fh:
                k = int(fh.read())
            pts = np.zeros((k, 3, 3), np.float32)
            pts[:, 1, 0] = 1; pts[:, 2, 1] = 1
            pts[:, :, 2] = np.arange(k)[:, None]
            return Animation(pts, [3], [0, 1, 2], metadata={"source": str(path)})
    '''))
    (site / "ajbroken.py").write_text("raise ImportError('needs libfoo')\n")
    dist = site / "ajfake-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ajfake\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[assetjump.formats]\nfake = ajfake\nbroken = ajbroken\n")
    monkeypatch.syspath_prepend(str(site))
    _registry.reset_plugins()
    yield tmp_path
    _registry.reset_plugins()
    for mod in ("ajfake", "ajbroken"):
        sys.modules.pop(mod, None)


def test_builtins_declared_as_data_without_import():
    names = [s.name for s in _registry.BUILTINS]
    assert names == ["usd", "gltf", "npz"]
    assert _registry.lookup("a.usdz").name == "usd"
    assert _registry.lookup("A.GLB").name == "gltf"
    assert _registry.lookup("a.npz", kind="analysis", mode="write").name == "npz"
    with pytest.raises(UnknownFormatError, match="cannot write sequence"):
        _registry.lookup("a.npz", kind="sequence", mode="write")


def test_longest_suffix_wins(plugin_path):
    spec = _registry.FormatSpec("jumpusda", (".jump.usda",), "assetjump.formats.npz",
                                origin="plugin")
    assert _registry._plugins is not None or _registry.all_formats()
    _registry._plugins = [*(_registry._plugins or []), spec]
    assert _registry.lookup("x.jump.usda").name == "jumpusda"
    assert _registry.lookup("x.usda").name == "usd"


def test_third_party_plugin_reads_a_file(plugin_path):
    f = plugin_path / "tri.fake"
    f.write_text("4")
    anim = aj.read(f)
    assert anim.n_frames == 4 and anim.n_points == 3
    np.testing.assert_array_equal(anim.points[:, 0, 2], [0, 1, 2, 3])
    assert aj.read(f, format="fake").n_frames == 4


def test_broken_plugin_is_listed_not_fatal(plugin_path, capsys):
    failed = _registry.failed_plugins()
    assert "broken" in failed and "needs libfoo" in failed["broken"]
    assert "fake" in [s.name for s in _registry.all_formats()]
    assert main(["plugins", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert "broken" in report["failed"]
    assert any(f["name"] == "fake" and f["origin"] == "plugin" for f in report["formats"])
    with pytest.raises(PluginLoadError, match="broken"):
        _registry.find_format(format="broken")


def test_unknown_suffix_and_format(tmp_path):
    f = tmp_path / "x.obj"
    f.write_text("v 0 0 0\n")
    with pytest.raises(UnknownFormatError, match=r"x\.obj.*'\.obj'"):
        aj.read(f)
    with pytest.raises(UnknownFormatError, match="unknown format 'nope'"):
        aj.read(f, format="nope")


def test_missing_file_is_read_error(tmp_path):
    with pytest.raises(ReadError, match="no such file"):
        aj.read(tmp_path / "missing.npz")


def test_npz_round_trip_and_determinism(tmp_path):
    a = wave(8, 60, seed=1)
    p1, p2 = tmp_path / "a.npz", tmp_path / "b.npz"
    aj.write(a, p1)
    aj.write(a, p2)
    assert p1.read_bytes() == p2.read_bytes()
    b = aj.read(p1)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.normals, b.normals)
    np.testing.assert_array_equal(a.times, b.times)
    assert b.metadata["source"] == str(p1)


def test_atomic_write_leaves_nothing_on_failure(tmp_path, monkeypatch):
    from assetjump.formats import npz

    target = tmp_path / "out.npz"
    target.write_bytes(b"old")

    def boom(obj, path, **kw):
        Path(path).write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(npz, "write", boom)
    with pytest.raises(KeyboardInterrupt):
        aj.write(wave(4, 20), target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.npz"]


def test_refuses_to_overwrite_its_input(tmp_path):
    p = tmp_path / "a.npz"
    aj.write(wave(4, 20), p)
    before = p.read_bytes()
    with pytest.raises(WriteError, match="refusing to overwrite the input"):
        aj.write(aj.read(p), p)
    assert p.read_bytes() == before


def test_corrupt_npz_is_read_error(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(ReadError, match=r"bad\.npz"):
        aj.read(p)


@pytest.mark.parametrize("suffix", [".glb", ".gltf", ".usda", ".usdc", ".npz"])
def test_unknown_options_are_refused_by_name(tmp_path: Path, suffix: str) -> None:
    """A misspelt option is an error naming it, for writing, reading and reading back, and
    nothing is written (it used to be ignored: ``compresion=`` wrote an uncompressed file)."""
    an = aj.analyze(wave(n_frames=40, n_points=60), n_components=3, n_velocity_components=2)
    out = tmp_path / f"x{suffix}"
    with pytest.raises(WriteError, match=r"unknown write option\(s\) 'compresion'"):
        aj.write(an, out, compresion="meshopt")
    assert list(tmp_path.iterdir()) == []
    aj.write(an, out)
    with pytest.raises(ReadError, match=r"'bogus'.*accepted"):
        aj.read_analysis(out, bogus=1)
    anim_out = tmp_path / f"anim{suffix}"
    aj.write(wave(n_frames=5, n_points=30), anim_out)
    with pytest.raises(ReadError, match=r"unknown read option\(s\) 'mseh'"):
        aj.read(anim_out, mseh="x")
