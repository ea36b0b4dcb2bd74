"""Write the bundled sample animation (a procedurally rigged walking figure) as USD and glTF.

Deterministic: the same assetjump version writes byte-identical files. Run from anywhere:

    python samples/make_samples.py [OUT_DIR]      # default: this folder

`assetjump demo` builds the same animation in memory, so the package needs no data files.
"""

from __future__ import annotations

import sys
from pathlib import Path

import assetjump as aj
from assetjump.testing.walker import walker


def main(out_dir: Path) -> list[Path]:
    anim = walker()
    out_dir.mkdir(parents=True, exist_ok=True)
    return [aj.write(anim, out_dir / f"walker.{ext}") for ext in ("usda", "usdc", "glb")]


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for path in main(target):
        print(path)
