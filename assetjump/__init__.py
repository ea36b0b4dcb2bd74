"""assetjump: endless and fixed-length mesh animation from USD and glTF, video-texture style.

The public API is imported lazily so ``import assetjump`` stays fast (no pxr, scipy or
OpenImageIO until used)::

    import assetjump as aj
    anim = aj.read("walk.glb")
    an = aj.analyze(anim, n_components=10, n_velocity_components=5)
    seq = aj.generate(an, n_frames=600, seed=7)
    aj.write(seq, "walk.long.glb")
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import (
    AnalysisError,
    AnimationError,
    AssetJumpError,
    MissingDependencyError,
    PluginLoadError,
    ReadError,
    RenderError,
    SynthesisError,
    UnknownFormatError,
    ValidationError,
    WriteError,
)

if TYPE_CHECKING:
    from .analysis import analyze
    from .analysis.result import Analysis, Loop, LoopTable
    from .animation import Animation, Clip, Part, Topology
    from .formats import read, read_analysis, write
    from .pipeline import Report, process
    from .render import contact_sheet
    from .synthesis import generate, generate_endless, quality_report, reconstruct
    from .synthesis.sequence import Sequence

# public name -> module that defines it (imported on first attribute access)
_LAZY = {
    "Animation": "assetjump.animation",
    "Clip": "assetjump.animation",
    "Part": "assetjump.animation",
    "Topology": "assetjump.animation",
    "Analysis": "assetjump.analysis.result",
    "Loop": "assetjump.analysis.result",
    "LoopTable": "assetjump.analysis.result",
    "Sequence": "assetjump.synthesis.sequence",
    "read": "assetjump.formats",
    "read_analysis": "assetjump.formats",
    "write": "assetjump.formats",
    "analyze": "assetjump.analysis",
    "generate": "assetjump.synthesis",
    "generate_endless": "assetjump.synthesis",
    "reconstruct": "assetjump.synthesis",
    "quality_report": "assetjump.synthesis",
    "contact_sheet": "assetjump.render",
    "process": "assetjump.pipeline",
    "Report": "assetjump.pipeline",
}

__all__ = [
    "AnalysisError",
    "AnimationError",
    "AssetJumpError",
    "MissingDependencyError",
    "PluginLoadError",
    "ReadError",
    "RenderError",
    "SynthesisError",
    "UnknownFormatError",
    "ValidationError",
    "WriteError",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'assetjump' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
