"""A render from Python equals `volcast render` of the same input and view, pixel for
pixel (the PNG the CLI writes, decoded independently of volcast)."""

import json

import numpy as np
import pytest

import volcast
from pngread import read_png

PHANTOM = "builtin:shepp-logan:48"


def cli_render(cli, tmp_path, spec, *flags):
    out = tmp_path / "cli.png"
    cli("render", spec, "-o", out, *flags)
    return read_png(out)


@pytest.mark.parametrize("engine", ["reference", "streaming", "conventional"])
def test_phantom_view_matches_cli(cli, tmp_path, engine):
    cam = volcast.Camera.orbit(azimuth=30, elevation=20)
    img = volcast.render(volcast.load(PHANTOM), cam, size=(64, 48), engine=engine)
    want = cli_render(
        cli, tmp_path, PHANTOM, "--size", "64x48", "--azimuth", 30, "--elevation", 20,
        "--engine", engine,
    )
    got = img.to_numpy()
    assert got.shape == (48, 64, 4)
    assert got.any(), "the phantom should be visible"
    np.testing.assert_array_equal(got, want)


def test_defaults_match_cli_defaults(cli, tmp_path):
    # Every default (size 512x512, orbit 0/0, zoom 1, fov 30, preset, step, background)
    # except the engine, which is named when Python's default differs from the core's.
    vol = volcast.load("builtin:shepp-logan:32")
    img = volcast.render(vol)
    want = cli_render(cli, tmp_path, "builtin:shepp-logan:32", "--engine", volcast.DEFAULT_ENGINE)
    assert img.size == (512, 512)
    np.testing.assert_array_equal(img.to_numpy(), want)


@pytest.mark.parametrize(
    "kwargs, flags",
    [
        (dict(shading=True), ["--shading"]),
        (dict(mode="mip", tf="grayscale"), ["--mode", "mip", "--tf", "grayscale"]),
        (dict(camera=volcast.Camera.orbit(azimuth=-60, zoom=1.7, ortho=True)),
         ["--azimuth", -60, "--zoom", 1.7, "--ortho"]),
        (dict(camera=volcast.Camera.orbit(elevation=45, fov=50), step=0.5),
         ["--elevation", 45, "--fov", 50, "--step", 0.5]),
        (dict(background="white", early_termination=None, k=4, tile_size=8),
         ["--background", "white", "--early-termination", "off", "--k", 4, "--tile-size", 8]),
        (dict(background=None), ["--background", "transparent"]),
        (dict(block_mask=False, refine=True, prefetch=True),
         ["--block-mask", "off", "--refine", "on", "--prefetch", "on"]),
        (dict(sub_blocks=False, leaf_boxes=False), ["--sub-blocks", "off", "--leaf-boxes", "off"]),
        (dict(merged_leaves=False), ["--merged-leaves", "off"]),
        (dict(layout="bricked", huge_pages=False), ["--layout", "bricked", "--huge-pages", "off"]),
        (dict(block_trust=False), ["--block-trust", "off"]),
        (dict(gathers="instructions"), ["--gathers", "instructions"]),
        (dict(table_lookup="linear"), ["--table-lookup", "linear"]),
    ],
)
def test_options_match_cli(cli, tmp_path, kwargs, flags):
    engine = volcast.DEFAULT_ENGINE
    img = volcast.render(volcast.load(PHANTOM), size=(40, 32), engine=engine, **kwargs)
    want = cli_render(cli, tmp_path, PHANTOM, "--size", "40x32", "--engine", engine, *flags)
    np.testing.assert_array_equal(img.to_numpy(), want)


def test_json_transfer_function_matches_cli(cli, tmp_path):
    tf = volcast.TransferFunction.from_points(
        [(0, 0, 0, 0, 0), (0.3, 0.2, 0.4, 1.0, 0.05), (1, 1, 0.8, 0.2, 0.6)],
        domain="relative",
        name="mine",
    )
    path = tmp_path / "mine.json"
    path.write_text(tf.to_json())
    vol = volcast.load(PHANTOM)
    a = volcast.render(vol, tf=tf, size=(32, 32), engine="reference")
    b = volcast.render(vol, tf=str(path), size=(32, 32), engine="reference")
    want = cli_render(cli, tmp_path, PHANTOM, "--size", "32x32", "--tf", path, "--engine", "reference")
    np.testing.assert_array_equal(a.to_numpy(), want)
    np.testing.assert_array_equal(b.to_numpy(), want)


def test_saved_png_is_the_cli_png(cli, tmp_path):
    img = volcast.render(volcast.load(PHANTOM), size=(32, 24), engine="reference")
    img.save(tmp_path / "py.png")
    want = cli_render(cli, tmp_path, PHANTOM, "--size", "32x24", "--engine", "reference")
    np.testing.assert_array_equal(read_png(tmp_path / "py.png"), want)
    assert img._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"


def test_stats_are_the_cli_json_fields(cli, tmp_path):
    img = volcast.render(volcast.load(PHANTOM), size=(32, 32), engine="reference")
    cli("render", PHANTOM, "--size", "32x32", "--engine", "reference",
        "-o", tmp_path / "x.png", "--json", tmp_path / "s.json")
    cli_stats = json.loads((tmp_path / "s.json").read_text())
    assert set(img.stats) == set(cli_stats)
    for key in ["samples_evaluated", "width", "height", "engine"]:
        assert img.stats[key] == cli_stats[key], key


def test_raw_file_and_numpy_copy_match_cli(cli, tmp_path, data):
    path = data / "paper" / "fuel_64x64x64_uint8.raw"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    flags = ["--size", "48x48", "--azimuth", 40, "--elevation", 10, "--engine", "reference"]
    want = cli_render(cli, tmp_path, path, *flags)
    cam = volcast.Camera.orbit(azimuth=40, elevation=10)
    loaded = volcast.load(path)
    assert loaded.default_tf == "fuel"
    img = volcast.render(loaded, cam, size=(48, 48), engine="reference")
    np.testing.assert_array_equal(img.to_numpy(), want)
    # The same voxels through numpy: the file is x fastest, i.e. [z, y, x] in C order.
    arr = np.fromfile(path, dtype=np.uint8).reshape(64, 64, 64)
    vol = volcast.Volume.from_numpy(arr)
    img2 = volcast.render(vol, cam, tf="fuel", size=(48, 48), engine="reference")
    np.testing.assert_array_equal(img2.to_numpy(), want)


def test_nibabel_volume_renders_like_the_cli(cli, tmp_path, data):
    nib = pytest.importorskip("nibabel")
    path = data / "mri" / "mni152_t1_2009a.nii.gz"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    flags = ["--size", "48x40", "--azimuth", 120, "--elevation", 15, "--engine", "reference"]
    out = tmp_path / "cli.png"
    p = cli("render", path, "-o", out, *flags, check=False)
    if p.returncode != 0:
        pytest.skip(f"this build of the CLI cannot read NIfTI yet: {p.stderr.strip()}")
    want = read_png(out)
    image = nib.load(str(path))
    vol = volcast.from_nibabel(image)
    assert vol.dims == image.shape[:3]
    assert np.allclose(vol.spacing, image.header.get_zooms()[:3])
    cam = volcast.Camera.orbit(azimuth=120, elevation=15)
    img = volcast.render(vol, cam, size=(48, 40), engine="reference")
    assert img.to_numpy().any()
    np.testing.assert_array_equal(img.to_numpy(), want)


def test_paraview_transfer_function_matches_cli(cli, tmp_path):
    path = tmp_path / "pv.json"
    path.write_text(json.dumps([{
        "Name": "test", "ColorSpace": "RGB",
        "RGBPoints": [0, 0.0, 0.0, 1.0, 128, 1.0, 0.5, 0.0, 255, 1.0, 1.0, 1.0],
        "Points": [0, 0.0, 0.5, 0.0, 40, 0.0, 0.5, 0.0, 80, 0.3, 0.5, 0.0, 255, 0.8, 0.5, 0.0],
    }]))
    p = cli("render", PHANTOM, "--size", "32x32", "--tf", path, "--engine", "reference",
            "-o", tmp_path / "cli.png", check=False)
    try:
        tf = volcast.TransferFunction.from_paraview(path)
    except OSError as e:
        pytest.skip(f"this build of volcast-io cannot read ParaView files yet: {e}")
    assert p.returncode == 0, p.stderr
    img = volcast.render(volcast.load(PHANTOM), tf=tf, size=(32, 32), engine="reference")
    np.testing.assert_array_equal(img.to_numpy(), read_png(tmp_path / "cli.png"))
