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



def from_nibabel(image) -> Volume:
    """A Volume from a nibabel image (NIfTI, ...), with the geometry ``volcast render``
    gives the same file: the voxel array (``image.dataobj``, scaled when the header asks),
    spacing from the affine's column lengths, and the affine converted from NIfTI's RAS
    world to volcast's LPS world (x and y negated) as direction and origin.
    """
    import numpy as np

    data = np.asanyarray(image.dataobj)
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    affine = np.asarray(image.affine, dtype=np.float64)
    lps = np.diag([-1.0, -1.0, 1.0]) @ affine[:3, :]
    spacing = np.linalg.norm(lps[:, :3], axis=0)
    if not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
        raise ValueError(f"the image's affine has a degenerate axis: spacing {spacing}")
    direction = lps[:, :3] / spacing
    return Volume.from_numpy(
        data,
        spacing=tuple(spacing),
        origin=tuple(lps[:, 3]),
        axes="xyz",
        direction=direction.tolist(),
    )


def progress_bar(desc: str = "rendering", *, stream=None):
    """A ``progress=`` callable for ``render``: a tqdm bar (``tqdm.auto``, a widget in
    notebooks) when tqdm is installed, else a one-line text bar on stderr; with
    ``stream``, always the text bar, written there. One bar per render::

        img = volcast.render(vol, size=(2048, 2048), progress=volcast.progress_bar())
    """
    if stream is None:
        try:
            from tqdm.auto import tqdm
        except ImportError:
            import sys

            stream = sys.stderr
        else:
            bar = tqdm(desc=desc, unit="tile")

            def report(done, total):
                bar.total = total
                bar.update(done - bar.n)
                if done >= total:
                    bar.close()

            return report

    def text(done, total):
        width = 30
        filled = width * done // max(total, 1)
        end = "\n" if done >= total else ""
        bar = "#" * filled + "." * (width - filled)
        stream.write(f"\r{desc} [{bar}] {done}/{total} tiles{end}")
        stream.flush()

    return text


__all__ = [
    "DEFAULT_ENGINE",
    "from_nibabel",
    "progress_bar",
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
