"""Outputs: deterministic bytes, atomic replacement, untouched inputs, clean interrupts.

- The same input, options and seed give byte-identical USD (usda/usdc/usdz), glTF
  (glb/gltf), PNG and npz files, within one process and across processes with different
  hash seeds (compared by SHA-256).
- A failing or interrupted write leaves an existing output byte-identical and no
  temporary file; the new output appears only complete; writing over the input is refused.
- Inputs are never modified (hash and mtime), also by the USD skinning bake.
- SIGINT during a long write exits 130 with no partial output.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import assetjump as aj
from assetjump.cli._main import main
from assetjump.errors import AssetJumpError, WriteError
from assetjump.testing import synthetic

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: _sha(p) for p in sorted(folder.iterdir()) if p.is_file()}


def _env(hash_seed: str) -> dict[str, str]:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    env.pop("PYTHONWARNINGS", None)
    return env


# -- determinism ----------------------------------------------------------------------
# Writes one of everything from one input file; prints {name: sha256}.
_WRITE_ALL = textwrap.dedent("""
    import hashlib, json, sys
    from pathlib import Path
    import assetjump as aj
    from assetjump.testing import synthetic

    src, out = Path(sys.argv[1]), Path(sys.argv[2])
    if not src.exists():
        aj.write(synthetic.wave(n_frames=40, n_points=64, seed=4), src)
    anim = aj.read(src)  # the same input file for every run (its path is in metadata)
    an = aj.analyze(anim, n_components=4, n_velocity_components=2)
    seq = aj.generate(an, n_frames=50, seed=11)
    rec = aj.reconstruct(an, seq)
    names = []
    for suffix in ("usda", "usdc", "usdz", "glb", "gltf", "npz"):
        if suffix != "npz":
            aj.write(seq, out / f"seq.{suffix}")
            names.append(f"seq.{suffix}")
        aj.write(an, out / f"an.{suffix}")
        aj.write(rec, out / f"rec.{suffix}")
        names += [f"an.{suffix}", f"rec.{suffix}"]
    aj.write(seq, out / "seq.points.usdc", bake="points")
    aj.write(seq, out / "seq.points.glb", bake="points")
    aj.contact_sheet(rec, out / "sheet.png", count=4, size=64)
    names += ["seq.points.usdc", "seq.points.glb", "sheet.png"]
    print(json.dumps({n: hashlib.sha256((out / n).read_bytes()).hexdigest()
                      for n in sorted(names)}))
""")


def _write_all(folder: Path, hash_seed: str) -> dict[str, str]:
    folder.mkdir()
    src = folder.parent / "src.npz"
    proc = subprocess.run([sys.executable, "-c", _WRITE_ALL, str(src), str(folder)], cwd=ROOT,
                          capture_output=True, text=True, env=_env(hash_seed), timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _write_all_here(folder: Path) -> dict[str, str]:
    """The same script in this process (warm caches, registries, schema plugins)."""
    import contextlib
    import io

    folder.mkdir()
    buf = io.StringIO()
    argv = sys.argv
    try:
        sys.argv = ["write_all", str(folder.parent / "src.npz"), str(folder)]
        with contextlib.redirect_stdout(buf):
            exec(compile(_WRITE_ALL, "<write_all>", "exec"), {"__name__": "write_all"})
    finally:
        sys.argv = argv
    return json.loads(buf.getvalue().strip().splitlines()[-1])


def test_outputs_identical_across_runs_and_processes(tmp_path):
    a = _write_all(tmp_path / "a", "1")
    b = _write_all(tmp_path / "b", "12345")
    assert len(a) == 20
    assert a == b, sorted(k for k in a if a[k] != b.get(k))
    c = _write_all_here(tmp_path / "c")
    d = _write_all_here(tmp_path / "d")
    assert c == d == a, sorted(k for k in a if not a[k] == c.get(k) == d.get(k))


def test_process_cli_identical_across_processes(tmp_path):
    """The build-system entry point: every file `process` writes, twice, by hash."""
    src = tmp_path / "walk.glb"
    aj.write(synthetic.wave(n_frames=36, n_points=48, seed=2), src)
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"sequences": [{"name": "long", "seconds": 2.0},
                                             {"name": "loop", "loop_length": "auto"}],
                               "analysis_formats": ["usda", "usdc", "glb", "gltf"],
                               "contact_sheet": {"count": 4, "size": 64}}))
    outs = []
    for i, seed in enumerate(("3", "999")):
        out = tmp_path / f"out{i}"
        proc = subprocess.run([sys.executable, "-m", "assetjump", "-q", "process", str(src),
                               "-o", str(out), "--config", str(cfg), "--seed", "5"],
                              cwd=ROOT, capture_output=True, text=True, env=_env(seed),
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        outs.append(_hashes(out))
    kinds = {Path(n).suffix for n in outs[0]}
    assert {".usda", ".usdc", ".glb", ".gltf", ".png"} <= kinds, outs[0]
    volatile = {n for n in outs[0] if n.endswith(".json")}  # reports carry timings
    assert {k: v for k, v in outs[0].items() if k not in volatile} == \
        {k: v for k, v in outs[1].items() if k not in volatile}


# -- atomic writes ----------------------------------------------------------------------
@pytest.fixture
def anim() -> aj.Animation:
    return synthetic.wave(n_frames=8, n_points=16, seed=5)


@pytest.mark.parametrize("suffix", [".usda", ".usdc", ".glb", ".gltf", ".npz"])
def test_failed_write_keeps_existing_output(tmp_path, anim, suffix, monkeypatch):
    from assetjump.formats import _registry

    target = tmp_path / f"out{suffix}"
    aj.write(anim, target)
    before = _sha(target)
    _, module = _registry.find_format(target, None, kind="animation", mode="write")
    real = module.write
    seen = {}

    def half_then_fail(obj, path, **opts):
        real(obj, path, **opts)
        seen["tmp"] = Path(path)
        seen["target_during"] = _sha(target)  # the old file is still in place
        with open(path, "r+b") as fh:
            fh.truncate(max(1, Path(path).stat().st_size // 2))
        raise WriteError("disk full (simulated)", path)

    monkeypatch.setattr(module, "write", half_then_fail)
    other = synthetic.wave(n_frames=9, n_points=16, seed=6)
    with pytest.raises(WriteError, match="simulated"):
        aj.write(other, target)
    assert seen["tmp"] != target and seen["tmp"].parent == target.parent
    assert seen["target_during"] == before
    assert _sha(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, MemoryError, RuntimeError])
def test_interrupted_write_leaves_nothing(tmp_path, anim, exc, monkeypatch):
    from assetjump.formats import gltf

    def boom(obj, path, **opts):
        Path(path).write_bytes(b"glTF partial")
        raise exc("stop")

    monkeypatch.setattr(gltf, "write", boom)
    target = tmp_path / "new.glb"
    with pytest.raises(exc):
        aj.write(anim, target)
    assert list(tmp_path.iterdir()) == []


def test_new_output_appears_complete(tmp_path, anim, monkeypatch):
    """While the writer runs, the target name does not exist yet."""
    from assetjump.formats import gltf

    real = gltf.write
    target = tmp_path / "x.glb"
    states = []

    def spy(obj, path, **opts):
        states.append(target.exists())
        real(obj, path, **opts)
        states.append(target.exists())

    monkeypatch.setattr(gltf, "write", spy)
    aj.write(anim, target)
    assert states == [False, False]
    assert aj.read(target).n_frames == anim.n_frames


def test_writer_that_writes_nothing_is_an_error(tmp_path, anim, monkeypatch):
    from assetjump.formats import npz

    monkeypatch.setattr(npz, "write", lambda obj, path, **o: None)
    with pytest.raises(WriteError, match="no data"):
        aj.write(anim, tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []


def test_output_permissions_follow_umask(tmp_path, anim):
    target = tmp_path / "x.usdc"
    aj.write(anim, target)
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_missing_output_folder(tmp_path, anim):
    with pytest.raises(WriteError, match="folder does not exist"):
        aj.write(anim, tmp_path / "nope" / "x.glb")


# -- inputs ---------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".usda", ".glb", ".gltf", ".npz"])
def test_refuses_to_overwrite_input(tmp_path, anim, suffix):
    src = tmp_path / f"src{suffix}"
    aj.write(anim, src)
    digest = _sha(src)
    back = aj.read(src)
    with pytest.raises(WriteError, match="overwrite the input"):
        aj.write(back, src)
    link = tmp_path / f"link{suffix}"
    link.symlink_to(src)
    with pytest.raises(WriteError, match="overwrite the input"):
        aj.write(back, link)
    an = aj.analyze(back, n_components=3, n_velocity_components=2)
    with pytest.raises(WriteError, match="overwrite the input"):
        aj.write(an, src)
    assert _sha(src) == digest
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([src.name, link.name])


def test_cli_refuses_to_overwrite_input(tmp_path, anim, capsys):
    src = tmp_path / "src.usda"
    aj.write(anim, src)
    digest = _sha(src)
    assert main(["analyze", str(src), "-o", str(src), "--components", "3"]) == 1
    err = capsys.readouterr()[1]
    assert len(err.splitlines()) == 1 and "overwrite the input" in err
    assert _sha(src) == digest


def test_reading_and_processing_never_modify_inputs(tmp_path, anim):
    src = tmp_path / "in.glb"
    aj.write(anim, src)
    for suffix in (".usda", ".usdc", ".gltf", ".npz"):
        aj.write(anim, tmp_path / f"in{suffix}")
    files = sorted(tmp_path.iterdir())
    before = {p: (_sha(p), p.stat().st_mtime_ns) for p in files}
    for p in files:
        a = aj.read(p)
        an = aj.analyze(a, n_components=3, n_velocity_components=2)
        seq = aj.generate(an, n_frames=12, seed=1)
        aj.write(seq, tmp_path / f"out_{p.stem}_{p.suffix[1:]}.glb")
        aj.write(an, tmp_path / f"an_{p.stem}_{p.suffix[1:]}.usda")
    assert {p: (_sha(p), p.stat().st_mtime_ns) for p in files} == before


def test_usd_skinning_bake_leaves_file_untouched(tmp_path):
    src = DATA / "usd" / "RiggedSimple.usdz"
    if not src.exists():
        pytest.skip("../shared/data/usd/RiggedSimple.usdz not available")
    copy = tmp_path / "RiggedSimple.usdz"
    copy.write_bytes(src.read_bytes())
    before = (_sha(copy), copy.stat().st_mtime_ns)
    anim2 = aj.read(copy)
    assert anim2.n_frames > 2
    aj.write(anim2, tmp_path / "baked.usdc")
    assert (_sha(copy), copy.stat().st_mtime_ns) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RiggedSimple.usdz", "baked.usdc"]


# -- interrupts -----------------------------------------------------------------------
def _interrupt_during_write(argv: list[str], out: Path) -> tuple[int, str]:
    """Start the CLI, wait until its temporary output file exists, send SIGINT.

    Returns the exit code and stderr.
    """
    proc = subprocess.Popen([sys.executable, "-m", "assetjump", *argv], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=_env("0"))
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if any(p.name.startswith(f".{out.stem}.") for p in out.parent.iterdir()):
                break
            time.sleep(0.002)
        started = proc.poll() is None
        if started:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    if not started:
        pytest.fail(f"the write never started or finished first (rc {proc.returncode}): "
                    f"{err[-800:]}")
    return proc.returncode, err


def test_interrupt_as_the_temporary_file_appears_leaves_nothing(tmp_path, monkeypatch, anim):
    # the race a SIGINT handled on another thread exposed: the file exists, the open has
    # not returned yet, and Python raises KeyboardInterrupt in the main thread right there
    from assetjump import _fileio

    real_open = os.open

    def open_then_interrupt(path, flags, mode=0o777):
        os.close(real_open(path, flags, mode))
        raise KeyboardInterrupt

    monkeypatch.setattr(_fileio.os, "open", open_then_interrupt)
    out = tmp_path / "out.npz"
    with pytest.raises(KeyboardInterrupt):
        aj.write(anim, out)
    assert list(tmp_path.iterdir()) == []


def test_sigint_during_long_bake_exits_130_without_output(tmp_path):
    big = tmp_path / "big.npz"
    aj.write(synthetic.wave(n_frames=60, n_points=3000, seed=8), big)
    an = tmp_path / "big.jump.npz"
    aj.write(aj.analyze(aj.read(big), n_components=6, n_velocity_components=2), an)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    old = out_dir / "long.usda"
    old.write_text("#usda 1.0\n")  # an existing output must survive the interrupt
    digest = _sha(old)
    rc, err = _interrupt_during_write(
        ["generate", str(an), "-o", str(old), "--frames", "3000", "--bake", "points",
         "--seed", "1"], old)
    assert rc == 130, err[-2000:]
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "assetjump: interrupted"
    assert [p.name for p in out_dir.iterdir()] == ["long.usda"]
    assert _sha(old) == digest


def test_sigint_during_process_leaves_no_partial_files(tmp_path):
    src = tmp_path / "big.npz"
    aj.write(synthetic.wave(n_frames=80, n_points=3000, seed=9), src)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"analysis_formats": ["usda"], "figure": False,
                               "sequences": [{"name": "long", "seconds": 60.0}],
                               "sequence_format": "usda"}))
    target = out_dir / "big.jump.usda"
    rc, err = _interrupt_during_write(
        ["process", str(src), "-o", str(out_dir), "--config", str(cfg)], target)
    assert rc == 130, err[-2000:]
    assert "Traceback" not in err
    leftovers = [p.name for p in out_dir.iterdir() if p.name.startswith(".")]
    assert leftovers == []
    for p in out_dir.iterdir():  # whatever was finished before the interrupt is complete
        if p.suffix == ".usda":
            try:
                aj.read_analysis(p) if ".jump." in p.name else aj.read(p)
            except AssetJumpError as exc:  # pragma: no cover - the assertion message
                pytest.fail(f"partial output {p.name}: {exc}")
