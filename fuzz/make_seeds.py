#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (fuzz/corpus/<target>/) and dictionaries
(fuzz/dict/<target>.dict) from the repository's own files and, when given, folders that mastsim
wrote (docs/fuzzing.md). The results are committed; run again after a format changes.

Usage: make_seeds.py [--dataset DIR]... [--calibration DIR]... [--handoff DIR]...
  --dataset DIR       a dataset folder (mastsim dataset): its JSON and CSV files, images as
                      empty files (the reader only checks that they exist), manifest.json as {}
  --calibration DIR   a calibration folder (mastsim calibrate cameras|mast)
  --handoff DIR       a handoff dataset with prediction CSVs in DIR/predictions/
The dataset, calibration and handoff_csv corpora (and dictionaries) come from such folders: run
without the folder's flag, the target's corpus is left as it is.
"""
import argparse
import base64
import json
import os
import re
import shutil
import struct
import sys
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")
DICTS = os.path.join(ROOT, "fuzz", "dict")


def read(path, mode="r"):
    with open(path, mode) as f:
        return f.read()


def files_input(files):
    """The multi-file form (fuzz/fuzz_files.hpp): '@@@ path' lines, each file after its line."""
    out = b""
    for rel, data in files:
        if isinstance(data, str):
            data = data.encode()
        out += b"@@@ " + rel.encode() + b"\n" + data
        if not out.endswith(b"\n"):
            out += b"\n"
    return out


class Corpus:
    def __init__(self, target):
        self.dir = os.path.join(CORPUS, target)
        shutil.rmtree(self.dir, ignore_errors=True)
        os.makedirs(self.dir)
        self.keys = set()

    def add(self, name, data):
        if isinstance(data, str):
            data = data.encode()
        assert len(data) <= 65536, (name, len(data))
        with open(os.path.join(self.dir, name), "wb") as f:
            f.write(data)

    def json_keys(self, text):
        for k in re.findall(r'"([A-Za-z_][A-Za-z0-9_]*)"\s*:', text):
            self.keys.add('"%s":' % k)

    def write_dict(self, target, extra=()):
        os.makedirs(DICTS, exist_ok=True)
        entries = sorted(self.keys | set(extra))
        with open(os.path.join(DICTS, target + ".dict"), "w") as f:
            f.write("# %s: keys and keywords of its seeds (fuzz/make_seeds.py)\n" % target)
            for e in entries:
                b = e.encode("latin-1") if all(ord(ch) < 256 for ch in e) else e.encode()
                f.write('"%s"\n' % "".join(chr(x) if 0x20 <= x < 0x7F and x not in (0x22, 0x5C) else "\\x%02X" % x
                                               for x in b))


def folder_files(d, empty_suffixes=(".png", ".exr"), empty_names=("manifest.json",)):
    out = []
    for dirpath, _, names in os.walk(d):
        for n in sorted(names):
            p = os.path.join(dirpath, n)
            rel = os.path.relpath(p, d)
            if n in empty_names:
                out.append((rel, "{}\n"))
            elif n.endswith(empty_suffixes):
                out.append((rel, ""))
            else:
                out.append((rel, read(p, "rb")))
    return sorted(out)


# ---------------------------------------------------------------------------------------------
def model_seeds():
    c = Corpus("model_file")
    for d in ("tests/data/good_models", "tests/data/bad_models", "data/flight-models"):
        for n in sorted(os.listdir(os.path.join(ROOT, d))):
            if n.endswith((".cahv", ".cahvor", ".cahvore")):
                c.add(d.replace("/", "_") + "_" + n, read(os.path.join(ROOT, d, n), "rb"))
    c.write_dict("model_file", ["Model =", "CAHV", "CAHVOR", "CAHVORE1", "CAHVORE2", "CAHVORE3,", "= perspective, linear",
                                "= perspective, distortion", "= fish-eye", "= general", "Dimensions =", "C =", "A =",
                                "H =", "V =", "O =", "R =", "E =", "T =", "P =", "S =", "S internal =", "Hs =", "Hc =",
                                "Vs =", "Vc =", "Theta =", "(-90.000000 deg)", "VALID_INTRINSICS_REGION =",
                                "LENSMODEL_OPENCV4 =", "# ", "1e308", "-1e-308", "4.9e-324", "nan", "inf", "+", "\r\n"])


def small_scene():
    """The render test's small scene (tests/cli/render_cli_test.cpp kSmallScene)."""
    text = read(os.path.join(ROOT, "tests", "cli", "render_cli_test.cpp"))
    return re.search(r'const char\* kSmallScene = R"\((.*?)\)";', text, re.S).group(1)


def scene_seeds():
    c = Corpus("scene_json")
    text = read(os.path.join(ROOT, "scenes", "default_scene.cpp"))
    default = re.search(r'R"json\((.*)\)json"', text, re.S).group(1)
    # The default terrain (32 m at 0.08 m) has more cells than the fuzz target runs
    # (fuzz/fuzz_targets.hpp kMaxFuzzTerrainCells), and so has the golden scene's (12 m at 0.1 m).
    default = json.loads(default.replace('"resolution_m": 0.08', '"resolution_m": 0.5'))
    # ... and one of its generated rocks (fuzz/fuzz_targets.hpp kMaxFuzzGeneratedRocks).
    default["rocks"] = default["rocks"][:1]
    default = json.dumps(default, indent=1)
    # The target reads rocks' glTF from scenes/assets/.
    scenes = {"default": default, "golden": read(os.path.join(ROOT, "golden", "scene.json")).replace("../scenes/assets/", "")
              .replace('"resolution_m": 0.1', '"resolution_m": 0.2'), "small": small_scene()}
    s = json.loads(scenes["small"])
    s["rocks"] = [{"name": "r", "position_m": [1, 1], "gltf": "rock_a.glb", "scale": 0.5},
                  {"name": "g", "position_m": [2, -1, -0.1], "generate": {"seed": 2, "size_m": 0.3},
                   "albedo": {"mean": 0.3, "range": [0.1, 0.5], "dust": 0.2}}]
    s["terrain"]["resolution_m"] = 0.25
    s["terrain"]["albedo"] = {"seed": 4, "pebble_cover": 0.2, "pebble_diameter_m": [0.01, 0.03]}
    s["lighting"] = {"sun_azimuth_deg": 100, "sun_elevation_deg": 30, "sky_ambient": 0.2}
    s["total_station"] = {"position_m": [-2, -2, -1.5], "yaw_deg": 20, "noise_m": 0.002}
    s["rover"]["mast"] = {"translation_m": [0.1, 0, -1.2], "pan_limits_rad": [-2, 2], "encoder_noise_rad": 0.0001}
    s["rover"]["cameras"].append({"name": "fish", "kind": "CAHVORE", "cahvore_type": 3, "position_m": [0.1, 0, -1.1],
                                  "width": 64, "height": 48, "imperfect": False})
    s["rover"]["prisms_m"] = [[0, 0.3, -0.5], [0, -0.3, -0.5], [-0.5, 0, -0.6]]
    s["boards"].append({"name": "b2", "position_m": [3, 1, -0.8], "face_toward_m": [0, 0, -1], "lean_deg": 10,
                        "rows": 4, "cols": 5, "tag_id": 7})
    scenes["everything"] = json.dumps(s, indent=1)
    for name, t in scenes.items():
        c.add(name + ".json", t)
        c.json_keys(t)
    c.write_dict("scene_json", ["CAHV", "CAHVOR", "CAHVORE", "masthead", "body", "texture", "true", "false", "null",
                                "1e308", "-0", "[", "]", "{", "}"])


def plan_seeds():
    c = Corpus("plan_json")
    for d in ("scenes/plans", "tests/data/plans"):
        for n in sorted(os.listdir(os.path.join(ROOT, d))):
            if n.endswith(".json"):
                t = read(os.path.join(ROOT, d, n))
                c.add(d.replace("/", "_") + "_" + n, t)
                c.json_keys(t)
    c.write_dict("plan_json", ["navcam_left", "navcam_right", "pancam_left", "pancam_right", "hazcam_left",
                               "hazcam_right", "navcam", "pancam", "hazcam", "camera-cal", "true", "false", "null"])


def png(width, height, pixels, channels=1, bits=8):
    """A PNG of 8-bit grey (channels 1) or RGBA (4) pixels, rows top first."""
    color = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    raw = b""
    step = width * channels * (bits // 8)
    for y in range(height):
        raw += b"\0" + bytes(pixels[y * step:(y + 1) * step])

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bits, color, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def gltf_parts(textured, indices_type=5123, mode=4, nodes=True):
    """A tetrahedron: JSON (dict) and its binary buffer."""
    pos = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    uv = [(0, 0), (1, 0), (0, 1), (1, 1)]
    idx = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
    fmt = {5121: "B", 5123: "H", 5125: "I"}[indices_type]
    b_pos = b"".join(struct.pack("<3f", *p) for p in pos)
    b_uv = b"".join(struct.pack("<2f", *t) for t in uv)
    b_idx = struct.pack("<%d%s" % (len(idx), fmt), *idx)
    while len(b_idx) % 4:
        b_idx += b"\0"
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": len(b_pos)},
             {"buffer": 0, "byteOffset": len(b_pos), "byteLength": len(b_uv)},
             {"buffer": 0, "byteOffset": len(b_pos) + len(b_uv), "byteLength": len(b_idx)}]
    bin_ = b_pos + b_uv + b_idx
    doc = {"asset": {"version": "2.0"},
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 1]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 2, "componentType": indices_type, "count": len(idx), "type": "SCALAR"}],
           "bufferViews": views,
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "mode": mode,
                                       "material": 0}]}],
           "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.4, 0.3, 1]}}]}
    if nodes:
        doc["nodes"] = [{"mesh": 0, "translation": [1, 2, 3], "rotation": [0, 0, 0.7071068, 0.7071068],
                         "scale": [1, 1, -1], "children": [1]}, {"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}]
        doc["scenes"] = [{"nodes": [0]}]
        doc["scene"] = 0
    image = None
    if textured:
        image = png(4, 4, [(17 * i) % 256 for i in range(16 * textured)], channels=textured)
        doc["textures"] = [{"source": 0, "sampler": 0}]
        doc["samplers"] = [{"wrapS": 10497, "wrapT": 10497}]
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    return doc, bin_, image


def glb(doc, bin_):
    text = json.dumps(doc, separators=(",", ":")).encode()
    while len(text) % 4:
        text += b" "
    while len(bin_) % 4:
        bin_ += b"\0"
    body = struct.pack("<I", len(text)) + b"JSON" + text + struct.pack("<I", len(bin_)) + b"BIN\0" + bin_
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def gltf_seeds():
    c = Corpus("gltf")
    for textured in (0, 1, 4):
        for itype in (5121, 5123, 5125):
            doc, bin_, image = gltf_parts(textured, itype)
            if image is not None:
                # In the .glb the image is a bufferView of the one buffer.
                d = json.loads(json.dumps(doc))
                off = len(bin_)
                d["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": len(image)})
                d["images"] = [{"bufferView": 3, "mimeType": "image/png"}]
                all_bin = bin_ + image
            else:
                d, all_bin = doc, bin_
            d["buffers"] = [{"byteLength": len(all_bin)}]
            c.add("tetra_t%d_i%d.glb" % (textured, itype), glb(d, all_bin))
            c.json_keys(json.dumps(d))
        # .gltf with data URIs, and with external files.
        doc, bin_, image = gltf_parts(textured, 5123)
        d = json.loads(json.dumps(doc))
        d["buffers"] = [{"byteLength": len(bin_), "uri": "data:application/octet-stream;base64," +
                         base64.b64encode(bin_).decode()}]
        if image is not None:
            d["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(image).decode()}]
        c.add("tetra_t%d_datauri.gltf" % textured, json.dumps(d, indent=1))
        d = json.loads(json.dumps(doc))
        d["buffers"] = [{"byteLength": len(bin_), "uri": "tetra.bin"}]
        files = [("model.gltf", json.dumps(d, indent=1)), ("tetra.bin", bin_)]
        if image is not None:
            d["images"] = [{"uri": "tex.png"}]
            files = [("model.gltf", json.dumps(d, indent=1)), ("tetra.bin", bin_), ("tex.png", image)]
        c.add("tetra_t%d_external.txt" % textured, files_input(files))
    for mode in (0, 5, 6):
        doc, bin_, _ = gltf_parts(0, 5123, mode=mode, nodes=False)
        doc["buffers"] = [{"byteLength": len(bin_)}]
        c.add("tetra_mode%d.glb" % mode, glb(doc, bin_))
    c.write_dict("gltf", ["glTF", "JSON", "BIN\x00", "data:application/octet-stream;base64,", "data:image/png;base64,",
                          "image/png", "image/jpeg", "POSITION", "TEXCOORD_0", "NORMAL", "VEC2", "VEC3", "SCALAR",
                          "5120", "5121", "5122", "5123", "5125", "5126", "@@@ tetra.bin\n", "@@@ tex.png\n",
                          "\x89PNG\r\n\x1a\n", "IHDR", "IDAT", "IEND"])


def kept(target, flag):
    """A corpus made from folders is left as it is when no folder is given (its seeds came from
    folders this run does not have)."""
    print("%-12s kept: no %s given" % (target, flag))


def dataset_seeds(dirs):
    if not dirs:
        return kept("dataset", "--dataset")
    c = Corpus("dataset")
    for k, d in enumerate(dirs):
        # The first three items only: an input of at most 64 KiB.
        ident = json.loads(read(os.path.join(d, "dataset.json")))
        keep = ident["items"][:3]
        ident["items"] = keep
        files = []
        for rel, data in folder_files(d):
            parts = rel.split("/")
            if parts[0] == "truth" or (parts[0] == "items" and parts[1][:-5] not in keep) or \
                    (parts[0] == "images" and parts[1] not in keep):
                continue
            if rel == "dataset.json":
                data = json.dumps(ident, indent=1) + "\n"
            elif rel.endswith(".csv"):
                lines = data.decode().split("\n")
                data = "\n".join([lines[0]] + [l for l in lines[1:] if l.split(",")[0] in keep]) + "\n"
            files.append((rel, data))
        # dataset.json first: the target's main file.
        files.sort(key=lambda f: (f[0] != "dataset.json", f[0]))
        c.add("dataset_%d.txt" % k, files_input(files))
        for rel, data in files:
            if rel.endswith(".json"):
                c.json_keys(data.decode() if isinstance(data, bytes) else data)
    c.write_dict("dataset", ["@@@ ", "@@@ items/", "@@@ images/", "item,camera,pan_rad,tilt_rad\n",
                             "item,target,kind,x_m,y_m,z_m\n", "tape", "prism", "masthead", "body", "CAHV", "CAHVOR",
                             "CAHVORE", "default", "off", "rocky8", "nan", "inf", "1e308"])


def calibration_seeds(dirs):
    if not dirs:
        return kept("calibration", "--calibration")
    c = Corpus("calibration")
    for k, d in enumerate(dirs):
        files = folder_files(d, empty_suffixes=(), empty_names=())
        keep = [f for f in files if f[0].endswith((".json", ".cahv", ".cahvor", ".cahvore")) and "report" not in f[0]]
        keep.sort(key=lambda f: (f[0] != "cameras.json", f[0]))
        # Within 64 KiB: the folder without its covariance file, and the first two cameras with theirs.
        c.add("calibration_%d_no_covariance.txt" % k, files_input([f for f in keep if f[0] != "cameras_covariance.json"]))
        files = dict(keep)
        cams = json.loads(files["cameras.json"])
        two = sorted(cams["cameras"])[:2]
        cams["cameras"] = {n: cams["cameras"][n] for n in two}
        small = [("cameras.json", json.dumps(cams, indent=1) + "\n")]
        small += [(cams["cameras"][n]["model"], files[cams["cameras"][n]["model"]]) for n in two]
        if "cameras_covariance.json" in files:
            cov = json.loads(files["cameras_covariance.json"])
            cov["pairs"] = [p for p in cov["pairs"] if p["rows"] in two and p["columns"] in two]
            small.append(("cameras_covariance.json", json.dumps(cov) + "\n"))
        small += [f for f in keep if f[0] == "mast.json" or f[0].startswith("masthead/")]
        c.add("calibration_%d_two_cameras.txt" % k, files_input(small))
        for rel, data in keep:
            if rel.endswith(".json"):
                c.json_keys(data.decode())
    c.write_dict("calibration", ["@@@ ", "@@@ mast.json\n", "@@@ cameras_covariance.json\n", "@@@ masthead/",
                                 "masthead", "body", "nan", "1e308", "Model =", "S =", "C =", "O ="])


HANDOFF_TARGETS = """target,kind,left_u,left_v,right_u,right_v
i0/tape/0,tape,100.5,200.25,90.5,200.25
i0/rock/1,rock,300,400,,
i1/terrain/0,terrain,10,20,5,20
"""
HANDOFF_TRUTH = """target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible
i0/tape/0,navcam_left,50.5,60.5,1,2,3,6.5,12.5,30,4.5,1
i0/tape/0,navcam_right,40.5,60.5,1,2,3,6.5,12.5,30,4.5,1
i0/rock/1,navcam_left,,,1,2,3,6.5,3,2,10,0
i1/terrain/0,navcam_left,10,10,4,5,6,2.5,0,100,179,1
"""
HANDOFF_PRED = """target,camera,u,v,status,score,time_us
i0/tape/0,navcam_left,50.25,60.75,ok,0.93,120
i0/tape/0,navcam_right,,,lost,,
i1/terrain/0,navcam_left,11,9,degraded,0.5,
"""


def handoff_seeds(dirs):
    if not dirs:
        return kept("handoff_csv", "--handoff")
    c = Corpus("handoff_csv")
    c.add("synthetic.txt", files_input([("targets.csv", HANDOFF_TARGETS), ("truth/targets.csv", HANDOFF_TRUTH),
                                        ("predictions/geometric.csv", HANDOFF_PRED),
                                        ("predictions/ncc.csv", HANDOFF_PRED.replace("ok", "degraded", 1))]))
    for k, d in enumerate(dirs):
        files = [("targets.csv", read(os.path.join(d, "targets.csv"))),
                 ("truth/targets.csv", read(os.path.join(d, "truth", "targets.csv")))]
        pred = os.path.join(d, "predictions")
        for n in sorted(os.listdir(pred)):
            if n.endswith(".csv"):
                files.append(("predictions/" + n, read(os.path.join(pred, n))))
        data = files_input(files)
        while len(data) > 65536:  # the largest input the targets are run with: drop rows
            files = [(r, "\n".join(t.split("\n")[: max(2, len(t.split("\n")) * 3 // 4)]) + "\n") for r, t in files]
            data = files_input(files)
        c.add("handoff_%d.txt" % k, data)
    c.write_dict("handoff_csv", ["@@@ predictions/", "@@@ truth/targets.csv\n", "target", "camera", "status", "ok",
                                 "lost", "degraded", "visible", "nan", "inf", "1e308", "-0", ",", "\r\n", "\xef\xbb\xbf"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", action="append", default=[])
    ap.add_argument("--calibration", action="append", default=[])
    ap.add_argument("--handoff", action="append", default=[])
    a = ap.parse_args()
    model_seeds()
    scene_seeds()
    plan_seeds()
    gltf_seeds()
    dataset_seeds(a.dataset)
    calibration_seeds(a.calibration)
    handoff_seeds(a.handoff)
    for t in sorted(os.listdir(CORPUS)):
        n = len(os.listdir(os.path.join(CORPUS, t)))
        print("%-12s %3d seeds" % (t, n))


if __name__ == "__main__":
    sys.exit(main())
