"""The rest of the API: transfer functions, cameras, images, the Renderer."""

import time

import numpy as np
import pytest

import volcast


@pytest.fixture(scope="module")
def vol():
    return volcast.load("builtin:shepp-logan:32")


def test_presets_and_points():
    names = [n for n, _ in volcast.presets()]
    assert "grayscale" in names and "shepp-logan" in names
    g = volcast.TransferFunction.preset("grayscale")
    assert g.domain == "relative" and g.points[-1] == (1.0, 1.0, 1.0, 1.0, 1.0)
    assert g.evaluate(0.5, (0.0, 1.0)) == (0.5, 0.5, 0.5, 0.5)
    same = volcast.TransferFunction.from_points(np.array(g.points), domain="relative", name="grayscale")
    assert same == g
    assert volcast.TransferFunction.from_json(g.to_json()) == g
    assert volcast.TransferFunction.load("grayscale") == g


def test_defaults_pick_the_clis_preset(vol):
    assert vol.default_tf == "shepp-logan"
    a = volcast.render(vol, size=(24, 24), engine="reference")
    b = volcast.render(vol, size=(24, 24), engine="reference", tf="shepp-logan")
    np.testing.assert_array_equal(a.to_float(), b.to_float())
    assert volcast.Volume.from_numpy(np.zeros((2, 2, 2), np.uint8)).default_tf == "grayscale"


def test_look_at_equals_the_orbit_it_resolves_to(vol):
    orbit = volcast.Camera.orbit(azimuth=25, elevation=-10, zoom=1.3)
    r = orbit.resolved(vol, (32, 32))
    eye = np.array(r["eye"])
    target = eye + np.array(r["forward"]) * np.linalg.norm(eye)
    look = volcast.Camera.look_at(tuple(eye), tuple(target), up=r["up"], fov=30)
    a = volcast.render(vol, orbit, size=(32, 32), engine="reference").to_float()
    b = volcast.render(vol, look, size=(32, 32), engine="reference").to_float()
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_image_outputs(vol):
    img = volcast.render(vol, size=(20, 10), engine="reference")
    assert img.size == (20, 10) and img.width == 20 and img.height == 10
    rgba = img.to_numpy()
    assert rgba.shape == (10, 20, 4) and rgba.dtype == np.uint8
    assert (rgba[..., 3] == 255).all(), "over the default black background"
    assert img.background == (0.0, 0.0, 0.0)
    f = img.to_float()
    assert f.shape == (10, 20, 4) and f.dtype == np.float32
    # Over black, colour is the premultiplied colour quantised.
    np.testing.assert_array_equal(rgba[..., :3], np.round(np.clip(f[..., :3], 0, 1) * 255))
    clear = img.to_numpy(background=None)
    np.testing.assert_array_equal(clear[..., 3], np.round(np.clip(f[..., 3], 0, 1) * 255))
    np.testing.assert_array_equal(np.asarray(img), rgba)
    s = img.stats
    assert s["width"] == 20 and s["engine"] == "reference" and s["frame_ms"] > 0


def test_engines_agree_without_early_termination(vol):
    # The fast engines skip empty space exactly (DESIGN.md §2): with early termination
    # off and the reference's interpolated table lookup their images equal the
    # reference to rounding; with the default nearest-entry lookup, to one 8-bit level.
    cam = volcast.Camera.orbit(azimuth=10, elevation=30)
    ref = volcast.render(vol, cam, size=(32, 32), engine="reference").to_float()
    for engine in ["conventional", "streaming"]:
        for lookup, atol in [("linear", 2e-3), ("nearest", 1 / 255)]:
            img = volcast.render(
                vol, cam, size=(32, 32), engine=engine, early_termination=None,
                table_lookup=lookup,
            )
            np.testing.assert_allclose(
                img.to_float(), ref, atol=atol, err_msg=f"{engine} {lookup}"
            )


def test_renderer_keeps_its_options(vol):
    r = volcast.Renderer(engine="reference")
    assert r.engine == "reference"
    a = r.render(vol, size=(16, 16))
    assert a.stats["engine"] == "reference"
    b = r.render(vol, size=(16, 16), engine="streaming")
    assert b.stats["engine"] == "streaming"
    assert r.render(vol, size=(16, 16)).stats["engine"] == "reference"


def test_renderer_second_view_is_measured(capsys):
    """Measures (does not assert) that a Renderer renders a second view faster than the
    first, which builds the octree and the volume layout."""
    arr = np.fromfunction(
        lambda z, y, x: ((x - 64) ** 2 + (y - 60) ** 2 + (z - 70) ** 2) < 45**2, (128, 128, 128)
    ).astype(np.uint8) * 200
    v = volcast.Volume.from_numpy(arr)
    r = volcast.Renderer(engine=volcast.DEFAULT_ENGINE)
    times = []
    for az in (0, 40, 80):
        t0 = time.perf_counter()
        r.render(v, volcast.Camera.orbit(azimuth=az), size=(128, 128))
        times.append((time.perf_counter() - t0) * 1e3)
    fresh = []
    for az in (40, 80):
        t0 = time.perf_counter()
        volcast.render(v, volcast.Camera.orbit(azimuth=az), size=(128, 128))
        fresh.append((time.perf_counter() - t0) * 1e3)
    with capsys.disabled():
        print(
            f"\n[measure] Renderer({volcast.DEFAULT_ENGINE}) 128^3 -> 128x128: first view "
            f"{times[0]:.1f} ms, second {times[1]:.1f} ms, third {times[2]:.1f} ms; "
            f"fresh render() calls {fresh[0]:.1f} / {fresh[1]:.1f} ms"
        )


def test_ctrl_c_cancels_a_render_and_the_renderer_works_after(vol, capsys):
    """A Ctrl-C (SIGINT, as `_thread.interrupt_main` delivers it) during a long render comes
    out of the render call as KeyboardInterrupt, and the renderer renders normally afterwards
    (its cancel flag cleared, its lock free). Another thread sends it once the first tiles are
    reported, so it arrives while the render runs on a machine of any speed. Python's own
    SIGINT handler is put in place for the test: a process started in the background inherits
    SIGINT ignored, and then `interrupt_main` does nothing (how it failed in session 14's
    clean-clone runs). That the render stops at its next tile rather than finishing is the core's
    `Renderer::set_cancel`, tested in crates/volcast/tests/engine_edges.rs; here the time it
    took is only reported."""
    import _thread
    import signal
    import threading

    r = volcast.Renderer(engine="reference")
    started = threading.Event()

    def progress(done, total):
        if done < total:
            started.set()

    def interrupt():
        if started.wait(timeout=60):
            _thread.interrupt_main()

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        sender = threading.Thread(target=interrupt, daemon=True)
        sender.start()
        t0 = time.perf_counter()
        # Seconds of work: the reference engine, 1024², a quarter-voxel step, shaded.
        with pytest.raises(KeyboardInterrupt):
            r.render(vol, size=(1024, 1024), step=0.25, shading=True, progress=progress)
        took = time.perf_counter() - t0
        sender.join()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert started.is_set()
    small = r.render(vol, size=(24, 24))
    fresh = volcast.Renderer(engine="reference").render(vol, size=(24, 24))
    np.testing.assert_array_equal(small.to_float(), fresh.to_float())
    with capsys.disabled():
        print(f"\n[measure] Ctrl-C after the first tiles: the render returned after {took:.2f} s")


@pytest.mark.parametrize("engine", ["reference", "conventional", "streaming"])
def test_progress_reports_tiles_up_to_the_whole_frame(vol, engine):
    """progress gets (tiles done, tiles in the frame) on the calling thread: never
    decreasing, ending at (total, total), where a 200 x 120 image in 16 x 16 tiles has
    13 x 8 = 104 of them; the image is the one rendered without it."""
    import threading

    calls = []
    threads = set()

    def progress(done, total):
        calls.append((done, total))
        threads.add(threading.get_ident())

    img = volcast.render(vol, size=(200, 120), engine=engine, tile_size=16, progress=progress)
    assert calls, "progress was never called"
    assert calls[-1] == (104, 104)
    assert all(t == 104 for _, t in calls)
    dones = [d for d, _ in calls]
    assert dones == sorted(set(dones)), dones
    assert threads == {threading.get_ident()}
    plain = volcast.render(vol, size=(200, 120), engine=engine, tile_size=16)
    np.testing.assert_array_equal(img.to_float(), plain.to_float())


def test_progress_bar_text_ends_full(vol):
    import io

    out = io.StringIO()
    volcast.render(vol, size=(200, 120), tile_size=16, progress=volcast.progress_bar(stream=out))
    text = out.getvalue()
    assert text.endswith("\rrendering [" + "#" * 30 + "] 104/104 tiles\n"), text[-80:]
    assert text.count("\n") == 1


def test_progress_bar_drives_tqdm_to_the_whole_frame(vol, monkeypatch):
    """With tqdm installed (CI installs it), progress_bar() is a tqdm bar that ends at
    total and is closed; recorded through a tqdm subclass."""
    tqdm_auto = pytest.importorskip("tqdm.auto")
    bars = []

    class Recording(tqdm_auto.tqdm):
        def __init__(self, *a, **k):
            import io

            super().__init__(*a, file=io.StringIO(), **k)
            self.closed_at = None
            bars.append(self)

        def close(self):
            self.closed_at = self.n
            super().close()

    monkeypatch.setattr(tqdm_auto, "tqdm", Recording)
    volcast.render(vol, size=(200, 120), tile_size=16, progress=volcast.progress_bar())
    assert len(bars) == 1
    assert bars[0].total == 104 and bars[0].closed_at == 104


def test_an_exception_in_progress_stops_the_render_and_comes_out(vol):
    class Enough(Exception):
        pass

    def progress(done, total):
        raise Enough(f"{done}/{total}")

    r = volcast.Renderer(engine="streaming")
    with pytest.raises(Enough):
        r.render(vol, size=(64, 64), progress=progress)
    after = r.render(vol, size=(24, 24))
    fresh = volcast.Renderer(engine="streaming").render(vol, size=(24, 24))
    np.testing.assert_array_equal(after.to_float(), fresh.to_float())
    with pytest.raises(TypeError, match="progress must be a callable"):
        r.render(vol, size=(24, 24), progress=5)


def test_type_stubs_cover_the_native_module():
    import ast
    from pathlib import Path

    pkg = Path(volcast.__file__).parent
    assert (pkg / "py.typed").exists()
    stub = ast.parse((pkg / "_volcast.pyi").read_text())
    defined = {n.name for n in stub.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    public = [n for n in vars(volcast._volcast) if not n.startswith("_") and n != "DEFAULT_ENGINE"]
    assert sorted(set(public) - defined) == []
    for cls in (n for n in stub.body if isinstance(n, ast.ClassDef)):
        real = getattr(volcast, cls.name)
        stubbed = {m.name for m in cls.body if isinstance(m, ast.FunctionDef)}
        assert [a for a in dir(real) if not a.startswith("__") and a not in stubbed] == [], cls.name
        assert [m for m in stubbed if not hasattr(real, m)] == [], cls.name
