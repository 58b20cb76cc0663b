#!/usr/bin/env python3
"""VTK peer renderer for `volcast bench peers`.

Renders the same volume, camera, transfer function, image size and sample distance as
volcast with VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) and its GPU ray
caster (vtkGPUVolumeRayCastMapper, here on Mesa's software OpenGL), and times warm frames
including a pixel read-back.

Two ways to run it:

  vtk_peer.py serve        JSON lines on stdin / stdout; volcast drives it so that volcast
                           and VTK frames alternate in one run (see docs/performance.md).
  vtk_peer.py job JOB.json runs a whole job file and prints one JSON result.

Commands of `serve` (one JSON object per line, one answer per line):
  {"cmd": "load", "raw": path, "dims": [x, y, z], "dtype": "uint8", "spacing": [..],
   "origin": [..], "tf": [[value, r, g, b, a], ...] (absolute values, a per unit distance),
   "unit_distance": u, "sample_distance": s, "shading": null | {"ambient", "diffuse",
   "specular", "shininess"}, "width": w, "height": h, "threads": n, "mappers": [..]}
  {"cmd": "render", "mapper": "fixed" | "gpu", "camera": {"eye", "target", "up",
   "fov_y_deg"}, "frames": n, "image": path or null}
      -> {"ok": true, "ms": [...], "cpu_ms": [...]} (wall clock and process CPU time of
         each timed frame, read-back included); the image (RGBA8 over black, top row first) is
         written raw to `image`.
  {"cmd": "quit"}

Off-screen rendering needs VTK's OSMesa window: the script sets
VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow unless it is set already (Debian:
apt-get install libosmesa6).
"""

import json
import os
import sys
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")

import numpy as np  # noqa: E402
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

DTYPES = {"uint8": np.uint8, "uint16": np.uint16, "int16": np.int16, "float32": np.float32}


class Peer:
    def __init__(self):
        self.windows = {}
        self.volume_data = None

    def load(self, job):
        dims = [int(d) for d in job["dims"]]
        dtype = DTYPES[job.get("dtype", "uint8")]
        count = dims[0] * dims[1] * dims[2]
        arr = np.fromfile(job["raw"], dtype=dtype, count=count)
        if arr.size != count:
            raise ValueError(f"{job['raw']}: {arr.size} voxels, expected {count}")
        if "upsample_to" in job and job["upsample_to"]:
            raise ValueError("upsampled volumes are passed as raw files written by volcast")
        image = vtk.vtkImageData()
        image.SetDimensions(*dims)
        image.SetSpacing(*job.get("spacing", [1.0, 1.0, 1.0]))
        image.SetOrigin(*job.get("origin", [0.0, 0.0, 0.0]))
        scalars = numpy_support.numpy_to_vtk(arr, deep=True)
        scalars.SetName("values")
        image.GetPointData().SetScalars(scalars)
        self.volume_data = image

        prop = vtk.vtkVolumeProperty()
        color = vtk.vtkColorTransferFunction()
        opacity = vtk.vtkPiecewiseFunction()
        for v, r, g, b, a in job["tf"]:
            color.AddRGBPoint(v, r, g, b)
            opacity.AddPoint(v, a)
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        prop.SetScalarOpacityUnitDistance(job["unit_distance"])
        prop.SetInterpolationTypeToLinear()
        shading = job.get("shading")
        if shading:
            prop.ShadeOn()
            prop.SetAmbient(shading["ambient"])
            prop.SetDiffuse(shading["diffuse"])
            prop.SetSpecular(shading["specular"])
            prop.SetSpecularPower(shading["shininess"])
        else:
            prop.ShadeOff()

        threads = int(job.get("threads", 2))
        vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(threads)
        w, h = int(job["width"]), int(job["height"])
        step = float(job["sample_distance"])
        self.windows = {}
        for name in job.get("mappers", ["fixed", "gpu"]):
            if name == "fixed":
                mapper = vtk.vtkFixedPointVolumeRayCastMapper()
                mapper.SetNumberOfThreads(threads)
                mapper.SetSampleDistance(step)
                mapper.SetInteractiveSampleDistance(step)
                mapper.SetImageSampleDistance(1.0)
                mapper.SetMinimumImageSampleDistance(1.0)
                mapper.SetMaximumImageSampleDistance(1.0)
                mapper.AutoAdjustSampleDistancesOff()
                mapper.IntermixIntersectingGeometryOff()
            elif name == "gpu":
                mapper = vtk.vtkGPUVolumeRayCastMapper()
                mapper.SetSampleDistance(step)
                mapper.AutoAdjustSampleDistancesOff()
                mapper.LockSampleDistanceToInputSpacingOff()
                mapper.SetUseJittering(0)
            else:
                raise ValueError(f"unknown mapper {name!r} (fixed, gpu)")
            mapper.SetInputData(image)
            volume = vtk.vtkVolume()
            volume.SetMapper(mapper)
            volume.SetProperty(prop)
            ren = vtk.vtkRenderer()
            ren.SetBackground(0.0, 0.0, 0.0)
            ren.AddVolume(volume)
            win = vtk.vtkRenderWindow()
            win.SetOffScreenRendering(1)
            win.SetMultiSamples(0)
            win.AddRenderer(ren)
            win.SetSize(w, h)
            self.windows[name] = (win, ren, mapper)
        info = {"ok": True, "vtk_version": vtk.vtkVersion.GetVTKVersion(), "mappers": list(self.windows)}
        win = next(iter(self.windows.values()))[0]
        win.Render()
        info["window_class"] = win.GetClassName()
        try:
            caps = win.ReportCapabilities()
            for line in caps.splitlines():
                if "OpenGL renderer string" in line or "OpenGL version string" in line:
                    key = "gl_renderer" if "renderer" in line else "gl_version"
                    info[key] = line.split(":", 1)[1].strip()
        except Exception:  # noqa: BLE001 (capabilities are informative only)
            pass
        return info

    def render(self, cmd):
        name = cmd["mapper"]
        if name not in self.windows:
            raise ValueError(f"mapper {name!r} was not loaded")
        win, ren, _ = self.windows[name]
        cam = ren.GetActiveCamera()
        c = cmd["camera"]
        cam.SetPosition(*c["eye"])
        cam.SetFocalPoint(*c["target"])
        cam.SetViewUp(*c["up"])
        cam.SetViewAngle(c["fov_y_deg"])
        cam.UseHorizontalViewAngleOff()
        cam.ParallelProjectionOff()
        ren.ResetCameraClippingRange()
        w, h = win.GetSize()
        pixels = vtk.vtkUnsignedCharArray()

        def frame():
            win.Render()
            win.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, pixels)

        frame()  # warm: tables, textures, gradients for this camera
        times = []
        cpu = []
        for _ in range(int(cmd.get("frames", 3))):
            c0 = time.process_time()
            t0 = time.perf_counter()
            frame()
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        out = cmd.get("image")
        if out:
            rgba = numpy_support.vtk_to_numpy(pixels).reshape(h, w, 4)[::-1].copy()
            rgba[:, :, 3] = 255  # composited over the black background
            rgba.tofile(out)
        return {"ok": True, "ms": times, "cpu_ms": cpu, "width": w, "height": h}


def serve():
    peer = Peer()
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            cmd = json.loads(line)
            if cmd["cmd"] == "quit":
                print(json.dumps({"ok": True}), flush=True)
                return
            if cmd["cmd"] == "load":
                reply = peer.load(cmd)
            elif cmd["cmd"] == "render":
                reply = peer.render(cmd)
            else:
                reply = {"ok": False, "error": f"unknown command {cmd['cmd']!r}"}
        except Exception as e:  # noqa: BLE001 (reported to the driver, which decides)
            reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        print(json.dumps(reply), flush=True)


def run_job(path):
    with open(path) as f:
        job = json.load(f)
    peer = Peer()
    result = {"load": peer.load(job["load"]), "renders": []}
    for r in job["renders"]:
        result["renders"].append(peer.render(r))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "serve":
        serve()
    elif len(sys.argv) >= 3 and sys.argv[1] == "job":
        run_job(sys.argv[2])
    else:
        sys.exit(__doc__)
