"""Bad input raises the Python exception a user expects, with the Rust message."""

import numpy as np
import pytest

import volcast

GOOD = np.zeros((4, 4, 4), np.uint8)


@pytest.fixture(scope="module")
def vol():
    return volcast.load("builtin:shepp-logan:16")


@pytest.mark.parametrize(
    "array, kwargs, exc, match",
    [
        (np.zeros((4, 4), np.uint8), {}, ValueError, "3-D array; got 2-D"),
        (np.zeros((2, 2, 2, 2), np.uint8), {}, ValueError, "3-D array; got 4-D"),
        (np.zeros((0, 4, 4), np.uint8), {}, ValueError, "empty"),
        (GOOD, dict(spacing=(1, float("nan"), 1)), ValueError, "spacing .* finite and positive"),
        (GOOD, dict(spacing=(1, -1, 1)), ValueError, "spacing .* finite and positive"),
        (GOOD, dict(spacing=(1, 1)), ValueError, "three values"),
        (GOOD, dict(spacing="abc"), TypeError, "spacing must be"),
        (GOOD, dict(origin=(0, float("inf"), 0)), ValueError, "origin .* finite"),
        (GOOD, dict(axes="zyy"), ValueError, "axes 'zyy'"),
        (GOOD, dict(direction=[[1, 1, 0], [0, 0, 0], [0, 0, 1]]), ValueError, "singular"),
        (GOOD, dict(direction=[[1, 0, 0], [1, 0, 0], [0, 0, 1]]), ValueError, "degenerate"),
        (GOOD, dict(direction=[[1, 0], [0, 1]]), ValueError, "3x3"),
        (np.array([[["a"]]]), {}, TypeError, "numeric array; got dtype str"),
        (np.zeros((2, 2, 2), np.complex64), {}, TypeError, "numeric array"),
        (np.zeros((2, 2, 2), object), {}, TypeError, "numeric array"),
    ],
)
def test_bad_arrays(array, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        volcast.Volume.from_numpy(array, **kwargs)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(tf="no-such-preset"), ValueError, "unknown preset 'no-such-preset'"),
        (dict(tf=42), TypeError, "tf must be"),
        (dict(tf="/nonexistent/tf.json"), FileNotFoundError, "/nonexistent/tf.json"),
        (dict(engine="warp"), ValueError, "engine 'warp' is unknown"),
        (dict(k=0), ValueError, "k 0 must be between 1 and 256"),
        (dict(k=-3), ValueError, "k -3 must not be negative"),
        (dict(k="eight"), TypeError, "k must be an integer; got str"),
        (dict(k=True), TypeError, "k must be an integer; got bool"),
        (dict(tile_size=0), ValueError, "tile-size 0"),
        (dict(early_termination=1.5), ValueError, "early-termination 1.5"),
        (dict(early_termination="sometimes"), ValueError, "early_termination 'sometimes'"),
        (dict(leaf_size=3), ValueError, "leaf-size 3 must be a power of two"),
        (dict(threads=0), ValueError, "threads must be at least 1"),
        (dict(simd="neon"), ValueError, "simd 'neon'"),
        (dict(emptiness="maybe"), ValueError, "emptiness 'maybe'"),
        (dict(no_such_option=1), TypeError, "unexpected keyword argument 'no_such_option'"),
        (dict(size=(0, 10)), ValueError, "size \\(0, 10\\)"),
        (dict(size=(100000, 10)), ValueError, "each side must be between 1 and"),
        (dict(size="big"), TypeError, "size"),
        (dict(step=float("nan")), ValueError, "step NaN"),
        (dict(step=0), ValueError, "step 0"),
        (dict(mode="xray"), ValueError, "mode 'xray' is unknown"),
        (dict(background="mauve"), ValueError, "background 'mauve'"),
        (dict(background=(2, 0, 0)), ValueError, "in 0..1"),
        (dict(shading="yes please"), TypeError, "shading must be"),
        (dict(shading={"shine": 3}), TypeError, "shading has no parameter 'shine'"),
        (dict(camera="front"), TypeError, "camera"),
    ],
)
def test_bad_render_arguments(vol, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        volcast.render(vol, **{"size": (16, 16), **kwargs})


def test_renderer_checks_its_options_up_front():
    with pytest.raises(ValueError, match="hash-bits 99"):
        volcast.Renderer(hash_bits=99)
    with pytest.raises(TypeError, match="unexpected keyword argument 'speed'"):
        volcast.Renderer(speed=11)


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda: volcast.Camera.orbit(zoom=0), ValueError, "zoom 0 must be positive"),
        (lambda: volcast.Camera.orbit(azimuth=float("nan")), ValueError, "azimuth is NaN"),
        (lambda: volcast.Camera.orbit(fov=180), ValueError, "fov 180"),
        (lambda: volcast.Camera.look_at((0, 0, 0), (0, 0, 0)), ValueError, "coincide"),
        (lambda: volcast.Camera.look_at((0, 0, 5), (0, 0, 0)), ValueError, "parallel"),
        (lambda: volcast.Camera.look_at((0, -5, 0), (0, 0, 0), ortho_height=-1), ValueError,
         "orthographic view height"),
        (lambda: volcast.TransferFunction.preset("nope"), ValueError, "unknown preset 'nope'.*grayscale"),
        (lambda: volcast.TransferFunction.from_points([]), ValueError, "no control points"),
        (lambda: volcast.TransferFunction.from_points([(0, 2, 0, 0, 0)]), ValueError, "in \\[0, 1\\]"),
        (lambda: volcast.TransferFunction.from_points([(5, 0, 0, 0, 0), (1, 0, 0, 0, 0)]),
         ValueError, "must not decrease"),
        (lambda: volcast.TransferFunction.from_points([(0, 0, 0)]), ValueError, "needs 5"),
        (lambda: volcast.TransferFunction.from_points("x"), TypeError, "points must be"),
        (lambda: volcast.TransferFunction.from_points([(0, 0, 0, 0, 0)], domain="log"), ValueError,
         "domain 'log'"),
        (lambda: volcast.TransferFunction.from_json("{"), ValueError, "invalid transfer function"),
        (lambda: volcast.load("/nonexistent/volume.raw"), FileNotFoundError, "/nonexistent/volume.raw"),
        (lambda: volcast.load("builtin:teapot"), ValueError, "unknown built-in volume"),
        (lambda: volcast.load("builtin:shepp-logan", dtype="int128"), ValueError, "dtype 'int128'"),
        (lambda: volcast.load(42), TypeError, "os.PathLike"),
    ],
)
def test_bad_values_elsewhere(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_malformed_file_is_an_oserror(tmp_path):
    p = tmp_path / "tiny_8x8x8_uint8.raw"
    p.write_bytes(b"\0" * 10)
    with pytest.raises(OSError, match="tiny_8x8x8_uint8.raw"):
        volcast.load(p)


def test_image_keyword_checks(vol):
    img = volcast.render(vol, size=(8, 8), engine="reference")
    with pytest.raises(TypeError, match="only 'background'"):
        img.to_numpy(colour="red")
    with pytest.raises(OSError, match="/nonexistent-dir"):
        img.save("/nonexistent-dir/x.png")
