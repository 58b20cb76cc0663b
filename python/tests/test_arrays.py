"""Volumes from numpy: layouts, dtypes, geometry."""

import threading
import warnings

import numpy as np
import pytest

import volcast


def blob(shape=(12, 10, 14), dtype=np.float32, scale=200.0):
    """A smooth, asymmetric blob indexed [z, y, x], so that a wrong axis order or a
    flipped axis changes the image."""
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n) for n in shape], indexing="ij")
    v = np.exp(-((x - 0.3) ** 2 * 3 + (y + 0.2) ** 2 * 5 + z**2 * 2)) + 0.3 * (x > 0.5)
    return (v * scale).astype(dtype)


def frame(vol, **kw):
    cam = volcast.Camera.orbit(azimuth=35, elevation=25)
    return volcast.render(vol, cam, size=(32, 32), engine="reference", tf="grayscale", **kw).to_float()


def test_voxels_keep_numpy_order():
    a = blob()
    v = volcast.Volume.from_numpy(a, spacing=(1.0, 2.0, 3.0), origin=(5, 6, 7))
    assert v.dims == (14, 10, 12) and v.shape == a.shape
    assert v.spacing == (1.0, 2.0, 3.0) and v.origin == (5.0, 6.0, 7.0)
    assert v.dtype == "float32" and v.nbytes == a.nbytes
    np.testing.assert_array_equal(v.to_numpy(), a)
    assert v.value_range == (float(a.min()), float(a.max()))


def test_c_fortran_and_strided_arrays_render_the_same():
    a = blob()
    ref = frame(volcast.Volume.from_numpy(a))
    assert ref[..., 3].max() > 0.1, "the blob should be visible"
    fortran = np.asfortranarray(a)
    big = np.zeros((a.shape[0] * 2, a.shape[1], a.shape[2] * 3), a.dtype)
    big[::2, :, ::3] = a
    strided = big[::2, :, ::3]
    reversed_copy = a[::-1, :, ::-1].copy()
    negative = reversed_copy[::-1, :, ::-1]
    for name, arr in [("fortran", fortran), ("strided", strided), ("negative strides", negative)]:
        assert not arr.flags.c_contiguous
        v = volcast.Volume.from_numpy(arr)
        np.testing.assert_array_equal(v.to_numpy(), a, err_msg=name)
        np.testing.assert_array_equal(frame(v), ref, err_msg=name)
    # [x, y, z] arrays (nibabel's order) with axes="xyz": a.T is that array.
    v = volcast.Volume.from_numpy(a.T, axes="xyz")
    np.testing.assert_array_equal(frame(v), ref)
    v = volcast.Volume.from_numpy(np.ascontiguousarray(a.T), axes="xyz")
    np.testing.assert_array_equal(frame(v), ref)


def test_wrong_axis_order_changes_the_image():
    a = blob()
    ref = frame(volcast.Volume.from_numpy(a))
    swapped = frame(volcast.Volume.from_numpy(np.ascontiguousarray(a.transpose(1, 0, 2))))
    assert not np.array_equal(ref, swapped)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32])
def test_supported_dtypes_are_read_directly(dtype):
    a = blob(dtype=dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = volcast.Volume.from_numpy(a)
    assert v.dtype == np.dtype(dtype).name
    np.testing.assert_array_equal(v.to_numpy(), a)
    # The same values in every type give the same image (grayscale spans the range).
    ref = frame(volcast.Volume.from_numpy(a.astype(np.float32)))
    np.testing.assert_allclose(frame(v), ref, atol=1e-6)


def test_int16_with_negative_values():
    a = (blob(dtype=np.float32) - 100).astype(np.int16)
    v = volcast.Volume.from_numpy(a)
    assert v.value_range[0] < 0
    assert frame(v)[..., 3].max() > 0.05


@pytest.mark.parametrize(
    "values, target",
    [
        (blob(dtype=np.float64), "float32"),
        (blob(dtype=np.float16, scale=1.0), "float32"),
        (blob(dtype=np.int64), "uint8"),
        (blob(dtype=np.int32, scale=3000), "uint16"),
        (blob(dtype=np.int32, scale=3000) - 2000, "int16"),
        (blob(dtype=np.int64, scale=1e6), "float32"),
        (blob(dtype=np.int8, scale=100), "int16"),
        (blob(dtype=np.uint32, scale=200), "uint8"),
        (blob() > 100, "uint8"),
        (blob(dtype=np.uint16).astype(">u2"), "uint16"),
    ],
)
def test_other_dtypes_are_converted_with_a_warning(values, target):
    with pytest.warns(UserWarning, match="converting"):
        v = volcast.Volume.from_numpy(values)
    assert v.dtype == target
    np.testing.assert_allclose(v.to_numpy(), values.astype(np.float64), rtol=1e-3)


def test_array_likes_are_accepted():
    nested = blob(shape=(3, 4, 5), dtype=np.uint8).tolist()
    with pytest.warns(UserWarning):  # Python ints arrive as int64
        v = volcast.Volume.from_numpy(nested)
    assert v.dims == (5, 4, 3)


def test_direction_and_nibabel_geometry():
    a = blob()
    d = [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]
    v = volcast.Volume.from_numpy(a, direction=d)
    assert v.direction == [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]
    nib = pytest.importorskip("nibabel")
    affine = np.array([[2.0, 0, 0, 10], [0, 3, 0, -20], [0, 0, 1.5, 5], [0, 0, 0, 1]])
    img = nib.Nifti1Image(a.T.copy(), affine)  # nibabel arrays are [x, y, z]
    w = volcast.from_nibabel(img)
    assert w.dims == (14, 10, 12)
    assert w.spacing == (2.0, 3.0, 1.5)
    # RAS → LPS: x and y negated.
    assert w.origin == (-10.0, 20.0, 5.0)
    assert w.direction == [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_array_equal(w.to_numpy(), a)


def test_render_releases_the_gil():
    vol = volcast.Volume.from_numpy(blob(shape=(64, 64, 64)))
    started, done = threading.Event(), threading.Event()

    def work():
        started.set()
        volcast.render(vol, size=(256, 256), engine="reference", threads=1)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    ticks = 0
    while not done.is_set():
        ticks += 1
    t.join()
    # With the GIL held for the whole render this loop could not run meanwhile.
    assert ticks > 1000, ticks


def test_a_bricked_volume_keeps_its_voxels_and_its_images():
    a = blob(shape=(21, 18, 23), dtype=np.uint8)
    v = volcast.Volume.from_numpy(a, spacing=(1.0, 1.5, 0.8))
    b = v.bricked(8)
    assert v.bricks is None and b.bricks == 8
    assert b.dims == v.dims and b.nbytes == v.nbytes and b.value_range == v.value_range
    np.testing.assert_array_equal(b.to_numpy(), a)
    cam = volcast.Camera.orbit(azimuth=35, elevation=25)
    for engine in ("reference", "streaming"):
        for shading in (False, True):
            want = volcast.render(v, cam, size=(40, 36), engine=engine, shading=shading)
            got = volcast.render(b, cam, size=(40, 36), engine=engine, shading=shading)
            # The same arithmetic up to the order of a few float operations.
            np.testing.assert_allclose(got.to_float(), want.to_float(), rtol=0, atol=1e-6)
    assert want.to_float()[..., 3].max() > 0.1
    with pytest.raises(ValueError):
        v.bricked(3)
