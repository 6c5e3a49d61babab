#!/usr/bin/env python3
"""mastsim against Blender Cycles on the same scene, camera, resolution, samples per pixel and
shadowing, on this machine, in one run (docs/render.md, "Against Blender Cycles"). A benchmark,
not a test. Prints JSON; writes OUT/mastsim.png, OUT/cycles.png and OUT/side_by_side.png.

    bench/cycles/cycles_bench.py [--mastsim build/mastsim] [--blender blender] [--camera navcam_left]
                                 [--pan 0] [--tilt -0.35] [--spp 16] [--threads N] [--out DIR] [SCENE]

Blender comes from scripts/install-deps.sh (Debian's blender).
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main():
    here = Path(__file__).resolve().parent
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default="")
    ap.add_argument("--mastsim", default=str(here.parent.parent / "build" / "mastsim"))
    ap.add_argument("--blender", default="blender")
    ap.add_argument("--camera", default="navcam_left")
    ap.add_argument("--pan", type=float, default=0.0)
    ap.add_argument("--tilt", type=float, default=-0.35)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="cycles_bench_"))
    out.mkdir(parents=True, exist_ok=True)
    scene = [a.scene] if a.scene else []
    pose = ["--pan", str(a.pan), "--tilt", str(a.tilt)]

    glb = out / "scene.glb"
    export = json.loads(subprocess.run([a.mastsim, "scene", "export", *scene, *pose, "--out", str(glb)],
                                       check=True, capture_output=True, text=True).stdout)
    print("bench: mastsim bench render ...", file=sys.stderr)
    ms = json.loads(subprocess.run([a.mastsim, "bench", "render", *scene, "--camera", a.camera, *pose,
                                    "--spp", str(a.spp), "--threads", str(a.threads)],
                                   check=True, capture_output=True, text=True).stdout)
    subprocess.run([a.mastsim, "render", *scene, "--camera", a.camera, *pose, "--spp", str(a.spp),
                    "--no-adaptive", "--no-noise", "--out", str(out / "mastsim_view")],
                   check=True, capture_output=True, text=True)
    print("bench: Blender Cycles ...", file=sys.stderr)
    cj = out / "cycles.json"
    p = subprocess.run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                        str(here / "render_cycles.py"), "--", str(glb), a.camera, str(a.spp), str(a.threads), str(cj)],
                       capture_output=True, text=True)
    if p.returncode != 0 or not cj.exists():
        print(p.stdout[-3000:], p.stderr[-3000:], sep="\n", file=sys.stderr)
        return 1
    cy = json.loads(cj.read_text())
    try:
        import cv2
        import numpy as np
        m = cv2.imread(str(out / "mastsim_view" / "image.png"), cv2.IMREAD_GRAYSCALE)
        c = cv2.imread(str(out / "cycles.png"), cv2.IMREAD_GRAYSCALE)
        side = np.hstack([m, np.full((m.shape[0], 8), 255, np.uint8), cv2.resize(c, (m.shape[1], m.shape[0]))])
        for text, x in (("mastsim", 10), ("Blender Cycles (pinhole approximation)", m.shape[1] + 18)):
            cv2.putText(side, text, (x, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2)
        cv2.imwrite(str(out / "side_by_side.png"), side)
        cv2.imwrite(str(out / "mastsim.png"), m)
    except ImportError:
        pass
    result = {
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": a.threads},
        "settings": {"camera": a.camera, "pan_rad": a.pan, "tilt_rad": a.tilt, "width": ms["width"],
                     "height": ms["height"], "spp": a.spp, "shadows": True,
                     "mastsim": "bench render: stratified spp per pixel, no adaptive refinement, sun shadow rays, "
                                "constant sky ambient; best of 3",
                     "cycles": cy["settings"]},
        "mastsim": {"fixed_frame_s": ms["fixed_frame_s"], "adaptive_frame_s": ms["frame_s"],
                    "world_build_s": ms["world_build_s"], "embree_isa": ms["embree_isa"],
                    "triangles": ms["triangles"]},
        "cycles": {"version": cy["version"], "first_render_s": cy["first_render_s"],
                   "second_render_s": cy["second_render_s"], "import_s": cy["import_s"]},
        "export": {"bytes": export["bytes"], "triangles": export["triangles"]},
        "ratio_cycles_over_mastsim": {
            "warm": cy["second_render_s"] / ms["fixed_frame_s"],
            "cold": cy["first_render_s"] / (ms["fixed_frame_s"] + ms["world_build_s"])},
        "out": str(out),
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
