"""Pictures: a numpy software rasterizer, contact sheets and the paper's figures.

Everything is drawn with numpy and written with OpenImageIO (PNG, JPEG, TIFF, EXR by
suffix) with a JSON provenance attribute; images are deterministic for the same inputs.
"""

from __future__ import annotations

from ._image import read_provenance
from .camera import Camera, fit_camera
from .figures import jump_map_figure, used_frames_figure
from .raster import Style, render
from .sheet import contact_sheet, render_cells

__all__ = [
    "Camera",
    "Style",
    "contact_sheet",
    "fit_camera",
    "jump_map_figure",
    "read_provenance",
    "render",
    "render_cells",
    "used_frames_figure",
]
