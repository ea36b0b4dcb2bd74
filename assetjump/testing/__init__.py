"""Deterministic synthetic animations shared by tests and benchmarks."""

from .synthetic import grid_topology, multi_clip, non_cyclic, paper_avatar, paper_skeleton, wave

__all__ = ["grid_topology", "multi_clip", "non_cyclic", "paper_avatar", "paper_skeleton", "wave"]
