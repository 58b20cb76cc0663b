"""Type stubs of the native module volcast._volcast (re-exported by ``volcast``)."""

from os import PathLike
from typing import Any, Callable, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
#: The engine `render` uses when none is named ("streaming" when it works in this build).
DEFAULT_ENGINE: str

Triple = Tuple[float, float, float]
ColorLike = Union[str, Sequence[float], None]
TfLike = Union["TransferFunction", str, None]
ShadingLike = Union[bool, None, dict]
StrPath = Union[str, "PathLike[str]"]

class Volume:
    """A scalar volume: voxels (held in Rust memory, x fastest), spacing and origin."""

    @staticmethod
    def from_numpy(
        array: npt.ArrayLike,
        spacing: Optional[Sequence[float]] = None,
        origin: Optional[Sequence[float]] = None,
        axes: str = "zyx",
        direction: Optional[Sequence[Sequence[float]]] = None,
    ) -> "Volume":
        """Makes a volume from a 3-D array.

        ``axes`` names the array's axes: "zyx" (default: ``array[z, y, x]``, numpy's C
        order with x fastest) or "xyz" (``array[x, y, z]``, as nibabel returns it), or any
        other permutation. ``spacing`` and ``origin`` are always (x, y, z), whatever
        ``axes`` says (spacing defaults to 1, origin to 0). ``direction`` is a 3×3 matrix
        whose column c is the world direction of index axis c (default identity).

        uint8, uint16, int16 and float32 are read directly. Other dtypes are converted
        with a ``UserWarning``: floats to float32, bool to uint8, integers to the
        narrowest of uint8 / uint16 / int16 that holds their values, else float32.
        C-ordered, Fortran-ordered and strided arrays are accepted; the voxels are copied
        once into the volume (a straight memory copy when the layout already runs x
        fastest).

        Raises ValueError (not 3-D, empty, bad axes, non-finite or non-positive spacing)
        and TypeError (non-numeric dtype).
        """
    def to_numpy(self) -> np.ndarray:
        """The voxels as a new array indexed [z, y, x] (C order)."""
    @property
    def dims(self) -> Tuple[int, int, int]:
        """Voxel counts (x, y, z)."""
    @property
    def shape(self) -> Tuple[int, int, int]:
        """Shape of ``to_numpy()``: (z, y, x)."""
    @property
    def spacing(self) -> Triple: ...
    @property
    def origin(self) -> Triple: ...
    @property
    def direction(self) -> list[list[float]]:
        """3×3 rows; column c is the world direction of index axis c."""
    @property
    def dtype(self) -> Literal["uint8", "uint16", "int16", "float32"]: ...
    @property
    def value_range(self) -> Tuple[float, float]:
        """(min, max) of the finite voxel values."""
    @property
    def nbytes(self) -> int: ...
    @property
    def default_tf(self) -> str:
        """The preset ``render`` uses when given no transfer function (as the CLI picks)."""
    @property
    def source(self) -> str:
        """The path or ``builtin:`` name it was loaded from, or "numpy"."""
    def bricked(self, size: int = 64) -> "Volume":
        """The same volume stored in bricks of ``size`` cells a side (4 to 256), as
        ``volcast render`` stores it: unshaded frames 1.04–1.17× faster on the paper's
        volumes, 4.7 % more memory than the voxels for bricks of 64. A copy: this volume
        stays as it is while you keep it. Images, ``to_numpy`` and every property but
        ``bricks`` are unchanged. ValueError for a size outside 4–256."""
    @property
    def bricks(self) -> Optional[int]:
        """The brick side when the voxels are stored in bricks (``bricked``), else None."""

def load(
    path: StrPath,
    dims: Optional[Tuple[int, int, int]] = None,
    dtype: Optional[str] = None,
    spacing: Optional[Sequence[float]] = None,
) -> Volume:
    """Loads a volume file or a ``builtin:shepp-logan[:N]`` / ``builtin:marschner-lobb[:N]``
    name, exactly as ``volcast render INPUT`` does. ``dims``, ``dtype`` and ``spacing``
    are the CLI's ``--dims``, ``--type`` and ``--spacing``.

    Raises FileNotFoundError, OSError (unreadable or malformed file) or ValueError.
    """

class TransferFunction:
    """Piecewise-linear RGBA over the data value; opacity per unit step (one voxel)."""

    @staticmethod
    def preset(name: str) -> "TransferFunction":
        """A named preset (``volcast.presets()``); ValueError when unknown."""
    @staticmethod
    def from_points(
        points: Union[Sequence[Sequence[float]], np.ndarray],
        domain: Literal["absolute", "relative"] = "absolute",
        name: str = "",
    ) -> "TransferFunction":
        """From control points ``(value, r, g, b, a)`` sorted by value; colours and
        opacity in [0, 1]. With ``domain="relative"`` values run 0..1 over the volume's
        value range."""
    @staticmethod
    def from_json(text: str) -> "TransferFunction":
        """volcast's JSON form ``{"name", "domain", "points": [[v, r, g, b, a], ...]}``."""
    @staticmethod
    def from_paraview(path: StrPath) -> "TransferFunction":
        """A ParaView colour-map / transfer-function JSON export (RGBPoints, Points)."""
    @staticmethod
    def load(spec: str) -> "TransferFunction":
        """A preset name or a JSON file path, as ``volcast render --tf`` takes it."""
    def to_json(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def domain(self) -> Literal["absolute", "relative"]: ...
    @property
    def points(self) -> list[Tuple[float, float, float, float, float]]: ...
    def evaluate(
        self, value: float, value_range: Tuple[float, float] = (0.0, 1.0)
    ) -> Tuple[float, float, float, float]:
        """Straight RGBA at ``value`` for a volume whose values span ``value_range``."""

def presets() -> list[Tuple[str, str]]:
    """(name, description) of every transfer-function preset."""

class Camera:
    """A view, fitted to the volume and image size when rendering."""

    @staticmethod
    def orbit(
        azimuth: float = 0.0,
        elevation: float = 0.0,
        zoom: float = 1.0,
        ortho: bool = False,
        fov: float = 30.0,
        pan: Tuple[float, float] = (0.0, 0.0),
    ) -> "Camera":
        """Orbit the volume's centre (degrees), as ``volcast render --azimuth
        --elevation --zoom --ortho --fov``. Azimuth 0, elevation 0 looks from -y towards
        +y with +z up; zoom 1 fits the volume's bounding sphere."""
    @staticmethod
    def look_at(
        eye: Triple,
        target: Triple,
        up: Triple = (0.0, 0.0, 1.0),
        fov: float = 30.0,
        ortho_height: Optional[float] = None,
    ) -> "Camera":
        """A camera at ``eye`` looking at ``target`` in world units; orthographic when
        ``ortho_height`` (world units shown vertically) is given."""
    def resolved(self, volume: Volume, size: Tuple[int, int] = (512, 512)) -> dict[str, Triple]:
        """World-space eye, forward, up and right of this view for ``volume``."""

class Image:
    """A rendered frame: premultiplied float RGBA, its background and its statistics."""

    def to_numpy(self, *, background: ColorLike = ...) -> np.ndarray:
        """H×W×4 uint8 RGBA, over the render's background (alpha 255) unless
        ``background=`` overrides it; transparent (None) gives straight colour and alpha.
        The pixels ``save`` writes."""
    def to_float(self) -> np.ndarray:
        """H×W×4 float32 premultiplied RGBA, as the engine produced it."""
    def __array__(self, dtype: Any = None, copy: Optional[bool] = None) -> np.ndarray: ...
    def save(self, path: StrPath, *, background: ColorLike = ...) -> None:
        """Writes a PNG (atomically), the same pixels as ``volcast render -o``."""
    def _repr_png_(self) -> bytes: ...
    @property
    def stats(self) -> dict[str, Any]:
        """Timings (ms) and counters of the frame: the CLI's ``--json`` output."""
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def size(self) -> Tuple[int, int]:
        """(width, height)."""
    @property
    def background(self) -> Optional[Triple]: ...

class Renderer:
    """Renders many views, keeping thread pools and acceleration structures (octree,
    classification, volume layout) between calls: later views of the same Volume object
    cost only the frame."""

    def __init__(
        self, engine: Optional[str] = None, threads: Optional[int] = None, **options: Any
    ) -> None:
        """Engine options given here are this renderer's defaults (see ``render``)."""
    def render(
        self,
        volume: Volume,
        camera: Optional[Camera] = None,
        tf: TfLike = None,
        size: Tuple[int, int] = (512, 512),
        mode: Literal["dvr", "mip"] = "dvr",
        step: float = 1.0,
        shading: ShadingLike = False,
        engine: Optional[str] = None,
        threads: Optional[int] = None,
        background: ColorLike = "black",
        progress: Optional[Callable[[int, int], Any]] = None,
        **options: Any,
    ) -> Image:
        """See ``volcast.render``."""
    @property
    def engine(self) -> str: ...

def render(
    volume: Volume,
    camera: Optional[Camera] = None,
    tf: TfLike = None,
    size: Tuple[int, int] = (512, 512),
    mode: Literal["dvr", "mip"] = "dvr",
    step: float = 1.0,
    shading: ShadingLike = False,
    engine: Optional[str] = None,
    threads: Optional[int] = None,
    background: ColorLike = "black",
    progress: Optional[Callable[[int, int], Any]] = None,
    **options: Any,
) -> Image:
    """Renders one image (the GIL is released meanwhile).

    Defaults are ``volcast render``'s: ``size`` is (width, height); the camera is
    ``Camera.orbit()``; ``tf`` is the volume's ``default_tf`` (grayscale, or the preset
    named after the file / phantom) and may be a TransferFunction, a preset name or a
    JSON path; ``step`` is in voxels of the smallest spacing; ``shading`` True is the
    CLI's ``--shading`` (or a dict of ambient, diffuse, specular, shininess);
    ``background`` a colour name, "#rrggbb", (r, g, b) in 0..1, or None / "transparent".

    ``engine`` is "reference", "conventional" or "streaming" (default
    ``DEFAULT_ENGINE``); ``threads`` defaults to every core. Engine options, named as the
    CLI's flags: early_termination (float in (0, 1], or None / False / "off"),
    tile_size, k, refine, block_mask, block_trust, sub_blocks, leaf_boxes, merged_leaves, hash_bits, hash_seed, leaf_size, layout ("bricked" / "linear")
    or bricked (bool), brick_size, huge_pages, prefetch, assignment ("static" / "dynamic"),
    pipeline ("split" / "fused"), producers, simd ("auto" / "scalar" / "avx2" /
    "avx512"), gathers ("auto" / "instructions" / "loads": how the AVX2 path fetches
    voxels), table_lookup ("nearest" / "linear": the transfer-function table's entry
    nearest a sample's value, or the two around it interpolated), emptiness ("opacity", "raw:N" or an int N).

    ``progress``, a callable, is called with (tiles done, tiles in the frame) on the
    calling thread while the render runs (at most every 50 ms, and once at the end with
    done == total); an exception it raises cancels the render and comes out of the call.
    Ctrl-C cancels the render too and raises KeyboardInterrupt.

    Raises ValueError for bad values (with the core's message), TypeError for wrong types
    or unknown keywords, OSError for unreadable transfer-function files.
    """
