"""Command-line interface: the only place in assetjump that prints or exits."""

from ._main import main

__all__ = ["main"]
