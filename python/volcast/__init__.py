"""volcast: volume ray casting (Kim & JaJa's streaming model) from Python.

numpy arrays or volume files in, images out::

    import numpy as np, volcast
    vol = volcast.Volume.from_numpy(np.random.rand(64, 64, 64).astype(np.float32))
    img = volcast.render(vol, volcast.Camera.orbit(azimuth=30, elevation=20), size=(256, 256))
    img.save("out.png"); rgba = img.to_numpy()   # H x W x 4 uint8

Defaults mirror ``volcast render``, so the same file and view give the same pixels.
"""

from ._volcast import (
    DEFAULT_ENGINE,
    Camera,
    Image,
    Renderer,
    TransferFunction,
    Volume,
    __version__,
    load,
    presets,
    render,
)

__all__ = [
    "DEFAULT_ENGINE",
    "Camera",
    "Image",
    "Renderer",
    "TransferFunction",
    "Volume",
    "__version__",
    "load",
    "presets",
    "render",
]
