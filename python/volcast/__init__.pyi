from typing import Callable, Optional, TextIO

from ._volcast import (
    DEFAULT_ENGINE as DEFAULT_ENGINE,
    Camera as Camera,
    Image as Image,
    Renderer as Renderer,
    TransferFunction as TransferFunction,
    Volume as Volume,
    __version__ as __version__,
    load as load,
    presets as presets,
    render as render,
)

def progress_bar(
    desc: str = "rendering", *, stream: Optional[TextIO] = None
) -> Callable[[int, int], None]:
    """A ``progress=`` callable for ``render``: a tqdm bar when tqdm is installed, else a
    text bar on stderr (or on ``stream``)."""

def from_nibabel(image: object) -> Volume:
    """A Volume from a nibabel image with the geometry ``volcast render`` gives the file
    (affine converted from RAS to LPS: spacing, direction, origin)."""
