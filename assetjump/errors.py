"""One exception tree for everything assetjump raises on purpose.

The library raises only subclasses of :class:`AssetJumpError`; the CLI is the one place
that turns them into a one-line message and an exit code. Every message names what it is
about (a file, a prim, a field) so a pipeline log line is enough to act on.
"""

from __future__ import annotations

import os


class AssetJumpError(Exception):
    """Base of every error assetjump raises on purpose.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    path : str or os.PathLike, optional
        The file the problem is about; prefixed to the message as ``path: message``.
    """

    def __init__(self, message: str, path: str | os.PathLike[str] | None = None) -> None:
        self.path = os.fspath(path) if path is not None else None
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


class ReadError(AssetJumpError):
    """A file could not be read: missing, malformed, unsafe, or not an animation."""


class WriteError(AssetJumpError):
    """An output could not be written (nothing partial is left behind)."""


class UnknownFormatError(AssetJumpError):
    """No registered format handles this suffix or format name."""


class PluginLoadError(AssetJumpError):
    """A format plugin failed to import; raised only when that plugin is used."""


class MissingDependencyError(AssetJumpError):
    """An optional dependency needed for this operation is not installed."""


class AnimationError(AssetJumpError):
    """An :class:`~assetjump.Animation` was built from invalid arrays (names the field)."""


class AnalysisError(AssetJumpError):
    """The analysis cannot be computed or an analysis asset is inconsistent."""


class SynthesisError(AssetJumpError):
    """A sequence cannot be generated as asked (unreachable target, no loop of a length)."""


class RenderError(AssetJumpError):
    """An image could not be rendered or written."""


class ValidationError(AssetJumpError):
    """An asset failed validation rules."""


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
]
