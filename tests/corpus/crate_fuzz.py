"""Out-of-process fuzzing of USD crate files (.usdc / .usdz), run by hand.

Corrupt crate data can crash usd-core itself (SIGSEGV) or make it allocate without bound
(measured: a mutated usdz got the process OOM-killed), which no in-process test can
survive, so this script reads mutated files in child processes under an address-space
limit (which turns runaway allocations into clean ReadErrors) and restarts a child after
each crash. It prints how many mutations were read, refused cleanly (ReadError), raised
MemoryError or something else, or crashed, and keeps the crashing files for a bug report.
Never run it without the limit on a shared machine.

Usage::

    python tests/corpus/crate_fuzz.py [--count 600] [--seed 1] [--suffix .usdc]
                                      [--limit-gb 3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import random
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import resource, sys
limit = int(float(sys.argv[3]) * (1 << 30))
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import assetjump as aj
folder, start = sys.argv[1], int(sys.argv[2])
names = sys.argv[4:]
for k in range(start, len(names)):
    print("start", k, flush=True)
    try:
        aj.read(f"{folder}/{names[k]}")
        print("read", k, flush=True)
    except aj.AssetJumpError as exc:
        print("refused", k, flush=True)
    except MemoryError:
        print("memory", k, flush=True)
    except Exception as exc:
        print("bare", k, type(exc).__name__, flush=True)
"""


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--suffix", default=".usdc", choices=[".usdc", ".usdz"])
    ap.add_argument("--limit-gb", type=float, default=3.0)
    ap.add_argument("--keep", type=Path, help="copy crashing files here")
    args = ap.parse_args(argv)

    import assetjump as aj
    from assetjump.testing import synthetic

    work = Path(tempfile.mkdtemp(prefix="crate-fuzz-"))
    try:
        base_path = work / f"base{args.suffix}"
        aj.write(synthetic.wave(n_frames=5, n_points=9, seed=1), base_path)
        base = base_path.read_bytes()
        rng = random.Random(args.seed)
        names = []
        for k in range(args.count):
            b = bytearray(base)
            for _ in range(rng.randint(1, 6)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            names.append(f"m{k}{args.suffix}")
            (work / names[-1]).write_bytes(bytes(b))
        outcome: dict[str, list[int]] = {"read": [], "refused": [], "memory": [], "bare": [],
                                         "crash": []}
        start = 0
        while start < len(names):
            # usd-core prints raw (not always UTF-8) diagnostics of corrupt files to stderr
            proc = subprocess.run([sys.executable, "-c", CHILD, str(work), str(start),
                                   str(args.limit_gb), *names], stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True, timeout=3600)
            last = start
            for line in proc.stdout.splitlines():
                word, k, *_ = line.split()
                last = int(k)
                if word != "start":
                    outcome[word].append(int(k))
            if proc.returncode == 0:
                break
            outcome["crash"].append(last)  # the child died on file `last`
            print(f"{names[last]}: child died with exit code {proc.returncode}")
            if args.keep:
                args.keep.mkdir(parents=True, exist_ok=True)
                shutil.copy(work / names[last], args.keep / names[last])
            start = last + 1
        for key, ks in outcome.items():
            shown = ks[:12] if key not in ("read", "refused") else ""
            print(f"{key:8s} {len(ks):5d}  {shown}")
        return 1 if outcome["crash"] or outcome["bare"] else 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
