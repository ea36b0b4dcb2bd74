"""Synthesis: random play, loops, steering between clips, blending, reconstruction.

``generate`` walks the analysis' jump map (exact, portable definition in
:mod:`assetjump.synthesis.walk`), ``reconstruct`` turns a sequence back into geometry.
"""

from ._rng import PCG32
from .loops import achievable_lengths, loop_sequence
from .quality import quality_report, quality_text
from .reconstruct import (
    Chunk,
    decode_source_frames,
    encode_source_frames,
    reconstruct,
    reconstruct_chunks,
)
from .sequence import TRANSITION_DTYPE, Sequence
from .steering import parse_schedule
from .walk import Frame, generate, generate_endless

__all__ = [
    "PCG32",
    "TRANSITION_DTYPE",
    "Chunk",
    "Frame",
    "Sequence",
    "achievable_lengths",
    "decode_source_frames",
    "encode_source_frames",
    "generate",
    "generate_endless",
    "loop_sequence",
    "parse_schedule",
    "quality_report",
    "quality_text",
    "reconstruct",
    "reconstruct_chunks",
]
