"""Measures what a Renderer saves on later views: the first view of a volume builds the
octree and the bricked layout, later views only render. Prints medians; no assertions.

    python renderer_reuse.py [VOLUME] [--size 256] [--views 7] [--engine streaming]
"""

import argparse
import os
import statistics
import time

import volcast


def main():
    ap = argparse.ArgumentParser()
    default = os.path.join(os.path.dirname(__file__), "../../../shared/data/paper/foot-lossy_256x256x256_uint8.raw")
    ap.add_argument("volume", nargs="?", default=default if os.path.exists(default) else "builtin:shepp-logan:256")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--views", type=int, default=7)
    ap.add_argument("--engine", default=volcast.DEFAULT_ENGINE)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args()

    vol = volcast.load(a.volume)
    size = (a.size, a.size)
    cams = [volcast.Camera.orbit(azimuth=17 + 41 * i, elevation=10 + 7 * (i % 3)) for i in range(a.views)]

    def timed(f):
        t0 = time.perf_counter()
        img = f()
        return (time.perf_counter() - t0) * 1e3, img.stats["frame_ms"]

    # Fresh: a new Renderer per view (what volcast.render does).
    fresh = [timed(lambda c=c: volcast.render(vol, c, size=size, engine=a.engine, threads=a.threads)) for c in cams]
    # Reused: one Renderer for all views.
    r = volcast.Renderer(engine=a.engine, threads=a.threads)
    reused = [timed(lambda c=c: r.render(vol, c, size=size)) for c in cams]

    med = lambda xs: statistics.median(xs)
    print(f"volume {a.volume} {vol.dims} {vol.dtype}, {a.size}x{a.size}, engine {a.engine}, "
          f"threads {a.threads or os.cpu_count()}, {a.views} views")
    print(f"  fresh render() per view : median {med([w for w, _ in fresh]):8.1f} ms wall "
          f"(core frame_ms {med([f for _, f in fresh]):.1f})")
    print(f"  Renderer, first view    : {reused[0][0]:8.1f} ms wall (core frame_ms {reused[0][1]:.1f})")
    later = reused[1:]
    print(f"  Renderer, later views   : median {med([w for w, _ in later]):8.1f} ms wall "
          f"(core frame_ms {med([f for _, f in later]):.1f})")
    print(f"  first / later           : {reused[0][0] / med([w for w, _ in later]):.2f}x")


if __name__ == "__main__":
    main()
