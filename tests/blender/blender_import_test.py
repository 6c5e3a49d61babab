#!/usr/bin/env python3
"""`mastsim scene export` opens in Blender: Debian's Blender imports the .glb with its own glTF
importer (import_in_blender.py), and what it made is checked against the export itself: every
node an object of the right type, every mesh with its vertex and triangle counts, every camera
where the export put it and with its field of view, the axes east-north-up, and a small Cycles
render through a camera that is not black.

    blender_import_test.py --mastsim build/mastsim [--blender /usr/bin/blender]
"""
import argparse
import json
import math
import struct
import subprocess
import sys
import tempfile
from pathlib import Path


def glb_json(path):
    data = Path(path).read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + n])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mastsim", required=True)
    ap.add_argument("--blender", default="blender")
    a = ap.parse_args()
    failures = []

    def check(ok, what):
        if not ok:
            failures.append(what)

    with tempfile.TemporaryDirectory() as tmp:
        glb = Path(tmp) / "scene.glb"
        summary = json.loads(subprocess.run(
            [a.mastsim, "scene", "export", "--out", str(glb), "--texel", "0.004", "--terrain-texel", "0.1",
             "--pan", "0.3", "--tilt", "-0.4"], check=True, capture_output=True, text=True).stdout)
        out = Path(tmp) / "blender.json"
        here = Path(__file__).resolve().parent
        p = subprocess.run([a.blender, "-b", "--factory-startup", "--python-exit-code", "1",
                            "--python", str(here / "import_in_blender.py"), "--", str(glb), str(out)],
                           capture_output=True, text=True, timeout=600)
        if p.returncode != 0 or not out.exists():
            print(p.stdout[-3000:], p.stderr[-3000:], sep="\n")
            print("FAIL: Blender did not import the export")
            return 1
        got = json.loads(out.read_text())
        doc = glb_json(glb)

    print(f"Blender {got['version']}: import {got['import']}, {len(got['objects'])} objects")
    check(got["import"] == ["FINISHED"], f"import returned {got['import']}")
    objs = got["objects"]
    # Blender's glTF import turns glTF's y up into its z up: (x, y, z)_blender = (x, -z, y)_glTF.
    # With the export's root node, Blender's axes are east, north, up of the site.
    nodes = doc["nodes"]
    for k, node in enumerate(nodes):
        name = node["name"]
        if name not in objs:
            failures.append(f"node {name} is not a Blender object")
            continue
        o = objs[name]
        if "mesh" in node:
            check(o["type"] == "MESH", f"{name}: {o['type']}, not a mesh")
            prims = doc["meshes"][node["mesh"]]["primitives"]
            tris = sum(doc["accessors"][p["indices"]]["count"] // 3 for p in prims)
            verts = sum(doc["accessors"][p["attributes"]["POSITION"]]["count"] for p in prims)
            check(o.get("polygons") == tris, f"{name}: {o.get('polygons')} polygons, the export has {tris} triangles")
            check(o.get("vertices") == verts, f"{name}: {o.get('vertices')} vertices, the export has {verts}")
        if "camera" in node:
            check(o["type"] == "CAMERA", f"{name}: {o['type']}, not a camera")
            cam = doc["cameras"][node["camera"]]
            e = cam["extras"]["mastsim"]
            # The camera centre C (site: x north, y east, z down) lands at (east, north, up).
            c = e["cahv_site"]["C"]
            want = (c[1], c[0], -c[2])
            err = math.dist(want, o["location"])
            check(err < 1e-5, f"{name}: at {o['location']}, C is at {want} ({err:.2e} m)")
            # It looks along A.
            av = e["cahv_site"]["A"]
            fwd = (av[1], av[0], -av[2])
            cosang = sum(x * y for x, y in zip(fwd, o["forward"]))
            check(cosang > 0.999, f"{name}: looks {o['forward']}, A is {fwd}")
            yfov = cam["perspective"]["yfov"]
            aspect = cam["perspective"]["aspectRatio"]
            xfov = 2 * math.atan(aspect * math.tan(yfov / 2))
            check(abs(o["angle_y"] - yfov) < 1e-4 or abs(o["angle_x"] - xfov) < 1e-4,
                  f"{name}: Blender's fields of view {o['angle_x']:.6f} x {o['angle_y']:.6f}, the export's {xfov:.6f} x {yfov:.6f}")
    n_cams = sum(1 for o in objs.values() if o["type"] == "CAMERA")
    check(n_cams == len(summary["cameras"]), f"{n_cams} cameras in Blender, {len(summary['cameras'])} exported")
    check(any(o["type"] == "LIGHT" for o in objs.values()), "no sun light")
    r = got["render"]
    check(bool(r) and r["max"] > 0.05, f"the Cycles render through navcam_left is black: {r}")
    print(f"Cycles 64 x 48 through {r.get('camera')}: mean {r.get('mean', 0):.3f}, max {r.get('max', 0):.3f}")
    for f in failures:
        print("FAIL:", f)
    print("ok" if not failures else f"{len(failures)} failures")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
