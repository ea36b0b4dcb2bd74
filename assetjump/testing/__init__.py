"""Deterministic synthetic animations shared by tests and benchmarks."""

from .synthetic import (
    ending_in_pose,
    grid_topology,
    long_performance,
    multi_clip,
    non_cyclic,
    one_shot,
    paper_avatar,
    paper_skeleton,
    quality_cases,
    wave,
    weak_clips,
)

__all__ = [
    "ending_in_pose", "grid_topology", "long_performance", "multi_clip", "non_cyclic", "one_shot",
    "paper_avatar", "paper_skeleton", "quality_cases", "wave", "weak_clips",
]
