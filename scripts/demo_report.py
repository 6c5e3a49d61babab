#!/usr/bin/python3
"""The demo's one-page HTML report: `demo_report.py OUT_DIR` writes OUT_DIR/report.html.

OUT_DIR is what `make demo` (scripts/demo.sh) writes, out/demo/ by default:

  <camera>/image.png, truth.json, camera.*   renders of the default scene, one per camera
  datasets/camera-cal, datasets/mast-cal      the calibration datasets
  calibration/, calibration-4/                camera and mast calibration (six and four parameters)
  pointing/, pointing-cal/                    the Table VI experiment, true and calibrated rig
  handoff-pn/, handoff-nh/                    the handoff experiments (each with calibrated/)
  approach/                                   the 10 m approach with tracking (Table I), if run

The page shows what was simulated, what the solvers recovered and how that compares with the
paper's figures (Kim, Ansar, Steele, "Rover mast calibration, exact camera pointing, and camera
handoff for visual target tracking"): Table V, Table VI, the handoffs of Figs. 6 and 8, Table I.

It is one self-contained file: inline CSS, every image embedded as a data: URI, no script and no
external resource. A missing or unreadable input renders as "not run"; with --strict, a section
that cannot be rendered is an error (exit 1) instead of a notice. The file is written atomically
(a temporary file in OUT_DIR, then renamed). Python 3 standard library only.
"""

import argparse
import base64
import glob
import html
import json
import math
import os
import re
import struct
import sys
import tempfile

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NUMERIC = re.compile(r"^(max |~)?[-−+]?(\d|—|\.\d)")  # table cells aligned right
CAMERAS = ["pancam_left", "pancam_right", "navcam_left", "navcam_right", "hazcam_left", "hazcam_right"]

# ---------------------------------------------------------------------------------------------
# The paper's figures (Kim, Ansar, Steele), as printed.

PAPER_TABLE_IV = {"t_m": [0.3443, -0.0043, -1.4572], "theta_rad": [-0.0088, -0.0181, 0.0027]}
# Table V: 2-D residual rms (x, y) in pixels, per camera pair and number of mast parameters.
PAPER_TABLE_V = {
    "pancam": {6: (0.854, 1.102), 4: (2.871, 22.294)},
    "navcam": {6: (1.129, 1.002), 4: (2.784, 7.934)},
}
# Table VI: rms pointing error (dx, dy) in pixels, first and second pointing, per aiming range (m).
PAPER_TABLE_VI = {
    10: {"first": (0.591, 1.219), "second": (0.527, 0.778)},
    6: {"first": (0.743, 1.243), "second": (0.596, 0.844)},
    2: {"first": (1.260, 0.925), "second": (0.672, 0.921)},
}
# Section V: the geometric handoff (Figs. 6 and 8) and the NCC refinement.
PAPER_HANDOFF = {
    "pn": {"max_px": 2.5, "bias_px": 1.5, "note": "Navcam 1024×768; bias from the reference-frame "
           "discrepancy between calibrations"},
    "nh": {"max_px": 4.0, "bias_px": 2.0, "note": "Hazcam 640×480 (6.4 px at 1024×768); larger "
           "vertical spread"},
}
PAPER_NCC_PX = 1.0
# Table I: 3-sigma errors in cm at 10 m: stereo range, approach without tracking (2 % navigation
# error), approach with ideal visual tracking and camera handoff.
PAPER_TABLE_I = [
    ("Pancam", "16 mm, FOV 17° × 13°, B = 30 cm", 9.7, 22.2, 1.5),
    ("Navcam", "6 mm, FOV 49° × 37°, B = 20 cm", 38.8, 43.7, 3.9),
    ("Hazcam", "2.3 mm, FOV 113° × 86°, B = 10 cm", 202.2, 203.2, 10.1),
]

HANDOFF_METHODS = {
    "geometric": "the paper's §V: triangulate the current pair's points, project into the next pair",
    "ncc-warped": "NCC refinement of the geometric prediction, template warped by the next pair's stereo",
    "ncc-warped-fused": "as ncc-warped, the warp's surface fitted to the finer current pair's stereo",
    "ncc-warped-oracle": "as ncc-warped with the renderer's depth instead of stereo (an oracle, ablation only)",
    "ncc": "peer: unwarped NCC template search",
    "ecc": "peer: OpenCV findTransformECC, affine",
}

# ---------------------------------------------------------------------------------------------
# Reading inputs.


class Raw(str):
    """A string of HTML that is inserted as is (everything else is escaped)."""


def esc(x):
    return x if isinstance(x, Raw) else html.escape(str(x), quote=True)


UNREADABLE = {}  # absolute path -> why it could not be read


def load_json(path):
    """The JSON object at path, or None if it is missing or unreadable (a warning is printed)."""
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
        if not isinstance(data, dict):
            raise ValueError(f"a JSON {type(data).__name__}, not an object")
        return data
    except (OSError, ValueError) as e:
        UNREADABLE[os.path.abspath(path)] = str(e)
        print(f"demo_report: {path}: unreadable, shown as not run ({e})", file=sys.stderr)
        return None


def get(obj, *keys):
    """obj[k0][k1]... or None when any step is missing or of the wrong type."""
    for k in keys:
        if isinstance(obj, dict):
            obj = obj.get(k)
        elif isinstance(obj, list) and isinstance(k, int) and -len(obj) <= k < len(obj):
            obj = obj[k]
        else:
            return None
    return obj


def num(x):
    """x as a finite float, or None."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def pair(x):
    """A two-number list as a tuple of floats (or Nones), or None."""
    if isinstance(x, (list, tuple)) and len(x) == 2:
        return num(x[0]), num(x[1])
    return None


def png_info(path):
    """(data bytes, width, height) of a PNG file, or None if it is missing or not a PNG."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    if len(data) < 24 or not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", data[16:24])
    return data, width, height


def model_focal_px(path):
    """The horizontal focal length in pixels (|A × H|) of a JPL model file, or None."""
    vec = {}
    try:
        with open(path, encoding="utf-8") as f:
            for line in f:
                name, sep, rest = line.partition("=")
                if sep and name.strip() in ("A", "H"):
                    vec[name.strip()] = [float(v) for v in rest.split()[:3]]
    except (OSError, ValueError):
        return None
    if len(vec.get("A", [])) != 3 or len(vec.get("H", [])) != 3:
        return None
    a, h = vec["A"], vec["H"]
    cross = [a[1] * h[2] - a[2] * h[1], a[2] * h[0] - a[0] * h[2], a[0] * h[1] - a[1] * h[0]]
    return math.sqrt(sum(c * c for c in cross))


# ---------------------------------------------------------------------------------------------
# Formatting.


def fmt(x, digits=3):
    """A number for a table: '—' for none, tiny values in e-notation, else fixed decimals."""
    x = num(x)
    if x is None:
        return "—"
    if x == 0:
        return "0"
    if abs(x) < 10 ** -digits:  # two significant digits: 0.00064, 8.9e-12
        return f"{x:.2g}"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.{digits}f}"


def fmt_xy(xy, digits=3):
    if not xy:
        return "—"
    return f"{fmt(xy[0], digits)} / {fmt(xy[1], digits)}"


def fmt_pct(x):
    x = num(x)
    return "—" if x is None else f"{100 * x:.1f} %"


def fmt_int(x):
    return str(x) if isinstance(x, int) and not isinstance(x, bool) else fmt(x)


def not_run(what):
    return f'<p class="notrun">not run: {esc(what)}</p>'


NOT_RUN_CELL = Raw('<span class="notrun">not run</span>')


def table(table_id, headers, rows, caption=None, paper_cols=(), row_classes=None, wrap_cols=()):
    """An HTML table. headers: strings; rows: lists of cells (Raw for HTML, the rest escaped).

    Cells do not wrap but for the wrap_cols; numbers are aligned right; paper_cols are shaded.
    """
    out = [f'<table id="{esc(table_id)}">']
    if caption:
        out.append(f"<caption>{esc(caption)}</caption>")
    out.append("<thead><tr>")
    for i, h in enumerate(headers):
        cls = ' class="paper"' if i in paper_cols else ""
        out.append(f"<th{cls}>{esc(h)}</th>")
    out.append("</tr></thead><tbody>")
    for r, row in enumerate(rows):
        rc = row_classes[r] if row_classes and row_classes[r] else ""
        out.append(f'<tr class="{rc}">' if rc else "<tr>")
        for i, cell in enumerate(row):
            classes = []
            if i in paper_cols:
                classes.append("paper")
            if i in wrap_cols:
                classes.append("wrap")
            if i > 0 and not isinstance(cell, Raw) and NUMERIC.match(str(cell)):
                classes.append("num")
            cls = f' class="{" ".join(classes)}"' if classes else ""
            out.append(f"<td{cls}>{esc(cell)}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def figure(path, caption, root):
    """An <figure> with the PNG at path embedded, or '' if it is missing."""
    info = png_info(path)
    if info is None:
        return ""
    data, width, height = info
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    rel = os.path.relpath(path, root)
    return (f'<figure><img src="{uri}" width="{width}" height="{height}" alt="{esc(rel)}">'
            f"<figcaption>{esc(caption)} <span class=\"path\">{esc(rel)}</span></figcaption></figure>")


def src(path, root):
    return Raw(f'<span class="path">{esc(os.path.relpath(path, root))}</span>')


# ---------------------------------------------------------------------------------------------
# The sections. Each takes the Report and returns HTML; missing inputs render as "not run".


class Report:
    """The inputs under one demo output folder, read once."""

    def __init__(self, root):
        self.root = root
        self.truth = {c: load_json(self.path(c, "truth.json")) for c in CAMERAS}
        self.cameras = load_json(self.path("calibration", "cameras_report.json"))
        self.mast = {6: load_json(self.path("calibration", "mast_report.json")),
                     4: load_json(self.path("calibration-4", "mast_report.json"))}
        self.pointing = {"pointing": load_json(self.path("pointing", "report.json")),
                         "pointing-cal": load_json(self.path("pointing-cal", "report.json"))}
        self.handoff = {}
        for key in ("pn", "nh"):
            d = f"handoff-{key}"
            self.handoff[key] = {
                "methods": load_json(self.path(d, "report.json")),
                "run": load_json(self.path(d, "predictions", "run.json")),
                "calibrated": load_json(self.path(d, "calibrated", "report.json")),
            }
        self.approach = load_json(self.path("approach", "report.json"))
        self.datasets = {p: load_json(self.path("datasets", p, "dataset.json"))
                         for p in ("camera-cal", "mast-cal")}

    def path(self, *parts):
        return os.path.join(self.root, *parts)

    def not_run(self, rel, what=""):
        """The notice for an input file (a path under the root) that is missing or unreadable."""
        why = UNREADABLE.get(os.path.abspath(self.path(rel)))
        return not_run(f"{rel}{what}" + (f" (unreadable: {why})" if why else ""))

    def software(self):
        for r in [self.pointing["pointing"], self.handoff["pn"]["methods"], self.approach,
                  *self.truth.values()]:
            if isinstance(get(r, "software"), str):
                return r["software"]
        return None


def worst(values):
    vals = [v for v in values if num(v) is not None]
    return max(vals) if vals else None


def section_glance(rep):
    rows = []

    def row(what, ours, paper, link):
        rows.append([Raw(f'<a href="#{link}">{esc(what)}</a>'), ours, paper])

    cams = get(rep.cameras, "cameras")
    aligned = worst(get(c, "truth", "projection_rms_px_aligned") for c in cams.values()) \
        if isinstance(cams, dict) else None
    row("Camera models vs truth, rms px, worst camera (rover-frame error removed)",
        fmt(aligned) if cams else NOT_RUN_CELL, "— (no truth on hardware)", "camera-calibration")
    for n, paper in ((6, 1.129), (4, 22.294)):
        res = get(rep.mast[n], "residual_rms_px")
        w = worst(v for xy in res.values() if isinstance(xy, list) for v in xy) \
            if isinstance(res, dict) else None
        row(f"Table V: mast calibration, {n} parameters, largest residual rms px",
            fmt(w) if rep.mast[n] else NOT_RUN_CELL, fmt(paper), "mast-calibration")
    for key, label in (("pointing", "true rig, exact correspondence"),
                       ("pointing-cal", "calibrated rig, matched correspondence")):
        r = rep.pointing[key]
        first = get(r, "first")
        w = worst(get(v, k) for v in first.values() for k in ("rms_dx_px", "rms_dy_px")) \
            if isinstance(first, dict) else None
        row(f"Table VI: first pointing, largest rms px ({label})",
            fmt(w) if r else NOT_RUN_CELL, fmt(1.260), "pointing")
    for key, name in (("pn", "Pancam → Navcam"), ("nh", "Navcam → Hazcam")):
        cal = rep.handoff[key]["calibrated"]
        g = get(cal, "methods", "geometric")
        if isinstance(g, dict) and g:
            mx = worst(get(c, "max_px") for c in g.values())
            bias = worst(math.hypot(*b) for b in (pair(get(c, "bias_px")) for c in g.values())
                         if b and None not in b)
            ours = f"max {fmt(mx)}, |bias| {fmt(bias)}"
            # The paper's way: against a person's click on the tapes in the next camera.
            pc = [c.get("against_person_clicks") for c in g.values() if isinstance(c, dict)]
            pc = [c for c in pc if isinstance(c, dict)]
            if pc:
                mx = worst(get(c, "max_px") for c in pc)
                bias = worst(math.hypot(*b) for b in (pair(get(c, "bias_px")) for c in pc) if b and None not in b)
                ours += f"; against a person's clicks, as the paper: max {fmt(mx)}, |bias| {fmt(bias)}"
        else:
            ours = NOT_RUN_CELL
        p = PAPER_HANDOFF[key]
        row(f"Handoff {name}, geometric, calibrated rig, px", ours,
            f"max {fmt(p['max_px'], 1)}, bias ~{fmt(p['bias_px'], 1)}", f"handoff-{key}-section")
    m = get(rep.handoff["nh"]["methods"], "methods", "ncc-warped")
    if isinstance(m, dict) and m:
        med = worst(get(c, "clean", "median_px") for c in m.values())
        ours = fmt(med)
    else:
        ours = NOT_RUN_CELL
    row("NCC refinement (ncc-warped) Navcam → Hazcam, median px, textured targets away from edges",
        ours, f"~{fmt(PAPER_NCC_PX, 0)}", "handoff-nh-section")
    s = get(rep.approach, "summary", "final_error_3sigma_m")
    ours = NOT_RUN_CELL if rep.approach is None else (
        "—" if num(s) is None else f"{fmt(100 * num(s), 2)} cm")
    row("Approach over 10 m with tracking, final target error, 3σ", ours,
        f"{fmt(PAPER_TABLE_I[0][4], 1)} cm", "approach")
    return ("<section id=\"at-a-glance\"><h2>At a glance</h2>"
            "<p>Each line: the figure mastsim measured on its own synthetic data, against the "
            "same figure the paper reports for the JPL Rocky8 rover. The synthetic rig knows its "
            "truth, so mastsim also scores every result against it (the sections below).</p>"
            + table("glance", ["result", "mastsim", "paper"], rows, paper_cols=(2,), wrap_cols=(0,))
            + "</section>")


def section_simulated(rep):
    parts = ['<section id="simulated"><h2>What was simulated</h2>']
    ds = rep.datasets["camera-cal"] or rep.datasets["mast-cal"]
    scene = get(ds, "scene", "name") or "the embedded default scene"
    parts.append(
        f"<p>Scene: <b>{esc(scene)}</b> (mastsim's embedded default scene: procedural terrain, "
        "dot-grid calibration boards with reflective tape and AprilTags, bricks with taped "
        "corners, rocks, and the four prisms on the rover). The rig is a Rocky8-like rover: "
        "Pancam and Navcam stereo pairs on a pan/tilt masthead, Hazcams on the body, imperfect "
        "cameras with exact JPL models (CAHVOR, CAHVORE for the Hazcam fish-eyes), and the "
        "paper's Table IV mast. Every image is rendered through the true model; the solvers "
        "only see images, encoder readings and total-station measurements.</p>")
    rows = []
    for cam in CAMERAS:
        t = rep.truth[cam]
        if not isinstance(t, dict):
            continue
        feats = t.get("features") if isinstance(t.get("features"), list) else []

        def count(kind):
            return sum(1 for f in feats if isinstance(f, dict) and f.get("kind") == kind
                       and f.get("visible"))
        model = t.get("model") if isinstance(t.get("model"), str) else ""
        kind = os.path.splitext(model)[1].lstrip(".").upper() or "—"
        focal = model_focal_px(rep.path(cam, model)) if model else None
        size = f"{t.get('width')} × {t.get('height')}" if t.get("width") else "—"
        rows.append([cam, kind, size, fmt(focal, 1), fmt(t.get("pan_rad"), 2), fmt(t.get("tilt_rad"), 2),
                     fmt_int(count("dot")), fmt_int(count("tape")), fmt_int(count("tag_corner")),
                     fmt_int(count("prism"))])
    if rows:
        parts.append(table("views", ["camera", "model", "pixels", "focal length (px)", "pan (rad)",
                                     "tilt (rad)", "visible dots", "tapes", "tag corners", "prisms"],
                           rows, caption="Renders of the default scene, one per camera "
                                         "(<camera>/image.png, truth.json)"))
    else:
        parts.append(not_run("no renders (<camera>/truth.json)"))
    figs = []
    for cam in ("pancam_left", "navcam_left", "hazcam_left"):
        t = rep.truth[cam]
        if isinstance(t, dict):
            figs.append(figure(rep.path(cam, "image.png"),
                               f"{cam} at pan {fmt(t.get('pan_rad'), 2)}, tilt {fmt(t.get('tilt_rad'), 2)} rad.",
                               rep.root))
    if not any(figs):  # no left camera: show whichever renders exist
        figs = [figure(rep.path(c, "image.png"), c, rep.root) for c in CAMERAS if rep.truth[c]]
    if any(figs):
        parts.append('<div class="grid3">' + "".join(figs) + "</div>")
    drows = []
    for plan, d in rep.datasets.items():
        if d is None:
            drows.append([plan, NOT_RUN_CELL, "", "", ""])
            continue
        images = len(glob.glob(rep.path("datasets", plan, "images", "*", "*.png")))
        try:
            with open(rep.path("datasets", plan, "total_station.csv"), encoding="utf-8") as f:
                shots = max(0, sum(1 for _ in f) - 1)
        except OSError:
            shots = None
        items = d.get("items") if isinstance(d.get("items"), list) else []
        drows.append([plan, fmt_int(len(items)), fmt_int(images), fmt_int(shots),
                      f"{d.get('noise', '—')}, seed {d.get('seed', '—')}, {d.get('spp', '—')} spp"])
    parts.append(table("datasets", ["dataset", "items", "images", "total-station rows", "noise"], drows,
                       caption="Calibration datasets without hardware (datasets/<plan>/): the paper's "
                               "Table II camera-calibration plan and Fig. 4 mast-calibration plan"))
    parts.append("</section>")
    return "".join(parts)


def section_camera_calibration(rep):
    parts = ['<section id="camera-calibration"><h2>Camera calibration</h2>']
    cams = get(rep.cameras, "cameras")
    if not isinstance(cams, dict) or not cams:
        parts.append(rep.not_run("calibration/cameras_report.json"))
        return "".join(parts) + "</section>"
    parts.append(
        "<p>CAHVOR / CAHVORE models fitted from the camera-calibration dataset alone (board dots "
        "in the images, tapes and prisms from the total station), in the rover frame the prisms "
        "define. <i>Residual</i> is the fit's own (model − measured); <i>vs truth</i> compares the "
        "fitted model with the true one over the image and includes the error of the rover frame "
        "estimated from the prisms (common to all cameras); <i>aligned</i> removes that frame "
        "error. OpenCV's calibrateCamera on the same points is the peer.</p>")
    rows = []
    for name in CAMERAS + sorted(set(cams) - set(CAMERAS)):
        c = cams.get(name)
        if not isinstance(c, dict):
            continue
        rows.append([name, c.get("kind", "—"), c.get("mount", "—"), fmt_int(c.get("images")),
                     fmt_int(c.get("points")), fmt_xy(pair(c.get("residual_rms_px"))),
                     f"{fmt(get(c, 'truth', 'projection_rms_px'))} / {fmt(get(c, 'truth', 'projection_max_px'))}",
                     fmt(get(c, "truth", "projection_rms_px_aligned")),
                     f"{fmt(get(c, 'opencv', 'truth', 'projection_rms_px'))} / "
                     f"{fmt(get(c, 'opencv', 'truth', 'projection_rms_px_aligned'))}"])
    parts.append(table("cameras", ["camera", "model", "mount", "images", "points",
                                   "residual rms x / y (px)", "vs truth rms / max (px)",
                                   "aligned rms (px)", "OpenCV vs truth rms / aligned (px)"],
                       rows, caption="calibration/cameras_report.json"))
    frames = get(rep.cameras, "rover_frames")
    if isinstance(frames, list) and frames:
        frows = []
        for i, fr in enumerate(frames):
            frows.append([str(i), fmt_int(get(fr, "prism_shots")), fmt(get(fr, "prism_rms_residual_mm"), 2),
                          ", ".join(fmt(v, 2) for v in (get(fr, "truth", "translation_mm") or [])) or "—",
                          ", ".join(fmt(v, 2) for v in (get(fr, "truth", "rotation_mrad") or [])) or "—"])
        parts.append(table("rover-frames", ["rover frame", "prism shots", "prism rms residual (mm)",
                                            "error vs truth x, y, z (mm)", "rotation error (mrad)"],
                           frows, caption="Rover frames from the prisms (0: mast cameras; 1: Hazcams, "
                                          "rover tilted back, as in the paper's Table II)"))
    parts.append("</section>")
    return "".join(parts)


def section_mast(rep):
    parts = ['<section id="mast-calibration"><h2>Mast calibration: Table V</h2>',
             "<p>The mast fit of the paper's eqs. 9–10 from the mast-calibration dataset: the six "
             "parameters ψ = (t<sub>xm</sub>, t<sub>ym</sub>, t<sub>zm</sub>, θ<sub>xm</sub>, "
             "θ<sub>ym</sub>, θ<sub>zm</sub>), and the four-parameter variant that assumes a "
             "vertical mast (θ<sub>xm</sub> = θ<sub>ym</sub> = 0). 2-D residual rms in pixels, "
             "beside the paper's Table V (its Pancam and Navcam rows, one figure per pair).</p>"]
    for n in (6, 4):
        if rep.mast[n] is None:
            parts.append(rep.not_run(f"calibration{'' if n == 6 else '-4'}/mast_report.json",
                                     f" ({n} parameters)"))
    names = set()
    for n in (6, 4):
        res = get(rep.mast[n], "residual_rms_px")
        if isinstance(res, dict):
            names |= set(res)
    names = [c for c in CAMERAS if c in names] + sorted(names - set(CAMERAS)) \
        or ["pancam_left", "pancam_right", "navcam_left", "navcam_right"]
    rows = []
    for cam in names:
        paper = PAPER_TABLE_V.get(cam.split("_")[0], {})
        row = [cam]
        for n in (6, 4):
            r = rep.mast[n]
            row.append(NOT_RUN_CELL if r is None else fmt_xy(pair(get(r, "residual_rms_px", cam))))
            row.append(fmt_xy(paper.get(n)))
        for n in (6, 4):
            r = rep.mast[n]
            row.append(NOT_RUN_CELL if r is None else fmt(get(r, "truth", "projection_rms_px_aligned", cam)))
        rows.append(row)
    parts.append(table("table-v", ["camera", "6 parameters x / y (px)", "paper 6 parameters",
                                   "4 parameters x / y (px)", "paper 4 parameters",
                                   "6 p. vs truth, aligned (px)", "4 p. vs truth, aligned (px)"],
                       rows, caption="Table V: mast calibration 2-D residual rms",
                       paper_cols=(2, 4)))
    # Table IV: psi recovered, the truth (recovered minus its error) and the paper's.
    prow = []
    labels = ["t_xm (m)", "t_ym (m)", "t_zm (m)", "θ_xm (rad)", "θ_ym (rad)", "θ_zm (rad)"]
    truth = [None] * 6
    for n in (6, 4):
        r = rep.mast[n]
        t, th = get(r, "mast", "translation_m"), get(r, "mast", "rotation_rad")
        te, re_ = get(r, "truth", "translation_error_mm"), get(r, "truth", "rotation_error_mrad")
        for i in range(3):
            if None not in (num(get(t, i)), num(get(te, i))) and truth[i] is None:
                truth[i] = num(t[i]) - num(te[i]) / 1000
            if None not in (num(get(th, i)), num(get(re_, i))) and truth[3 + i] is None:
                truth[3 + i] = num(th[i]) - num(re_[i]) / 1000
    paper = PAPER_TABLE_IV["t_m"] + PAPER_TABLE_IV["theta_rad"]
    for i, label in enumerate(labels):
        row = [label]
        for n in (6, 4):
            r = rep.mast[n]
            v = get(r, "mast", "translation_m", i) if i < 3 else get(r, "mast", "rotation_rad", i - 3)
            sig = get(r, "mast", "translation_sigma_mm", i) if i < 3 else \
                get(r, "mast", "rotation_sigma_mrad", i - 3)
            if r is None:
                row.append(NOT_RUN_CELL)
            else:
                unit = "mm" if i < 3 else "mrad"
                if num(sig):
                    row.append(f"{fmt(v, 4)} (σ {fmt(sig, 2)} {unit})")
                else:  # the four-parameter fit holds θ_xm = θ_ym = 0
                    row.append(f"{fmt(v, 4)} (held)" if num(v) == 0 and num(sig) == 0 else fmt(v, 4))
        row += [fmt(truth[i], 4), fmt(paper[i], 4)]
        prow.append(row)
    parts.append(table("table-iv", ["parameter", "6-parameter fit", "4-parameter fit", "truth",
                                    "paper Table IV"], prow,
                       caption="ψ recovered; the synthetic mast is built with the paper's Table IV values",
                       paper_cols=(4,)))
    parts.append("</section>")
    return "".join(parts)


def range_key(key):
    """A report's range key ("10", "6", "2.5") as a number (int when whole), or None."""
    try:
        x = float(key)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(x):
        return None
    return int(x) if x == int(x) else x


def section_pointing(rep):
    parts = ['<section id="pointing"><h2>Exact camera pointing: Table VI</h2>',
             "<p>The paper's experiment, rendered: a target is clicked in the Navcam left image, "
             "found in the right, triangulated; the mast is pointed with the closed-form pan/tilt "
             "solution so the target lands on the image centre, the new view is rendered and the "
             "landing measured; then once more. rms Δx / Δy in pixels. <i>Exact</i>: the true "
             "landing; <i>detected</i>: the landing found by image matching, as a rover would "
             "measure it.</p>"]
    rows, classes = [], []
    for key in ("pointing", "pointing-cal"):
        r = rep.pointing[key]
        if r is None:
            parts.append(rep.not_run(f"{key}/report.json"))
            rows.append([key, "", NOT_RUN_CELL, "", "", "", "", "", ""])
            classes.append("")
            continue
        label = f"{key}: {r.get('rig', '?')} rig, {r.get('correspondence', '?')} correspondence, " \
                f"{r.get('trials_per_range', '?')} trials/range, noise {r.get('noise', '?')}"
        first, second = r.get("first") or {}, r.get("second") or {}
        ranges = {range_key(k): k for k in first if range_key(k) is not None}
        for rk in sorted(set(ranges) | set(PAPER_TABLE_VI), reverse=True):
            k = ranges.get(rk)
            paper = PAPER_TABLE_VI.get(rk, {})
            if k is None:
                ours = [NOT_RUN_CELL, "", "", "", ""]
            else:
                f, s = first.get(k) or {}, second.get(k) or {}
                failures = get(r, "failures", k)
                ours = [fmt_int(f.get("n")),
                        fmt_xy((f.get("rms_dx_px"), f.get("rms_dy_px"))),
                        fmt_xy((s.get("rms_dx_px"), s.get("rms_dy_px"))),
                        fmt_xy((get(f, "detected", "rms_dx_px"), get(f, "detected", "rms_dy_px"))),
                        fmt_xy((get(s, "detected", "rms_dx_px"), get(s, "detected", "rms_dy_px")))]
                failed = sum(v for v in failures.values() if isinstance(v, int)) \
                    if isinstance(failures, dict) else 0
                if failed:
                    reasons = ", ".join(f"{why} {n}" for why, n in failures.items())
                    ours[0] += f" ({failed} failed: {reasons})"
            rows.append([label, f"{rk} m"] + ours + [fmt_xy(paper.get("first")), fmt_xy(paper.get("second"))])
            classes.append("")
            label = ""
    parts.append(table("table-vi", ["run", "range", "n", "first, exact", "second, exact",
                                    "first, detected", "second, detected", "paper first",
                                    "paper second"], rows,
                       caption="Table VI: camera pointing rms pixel errors Δx / Δy",
                       paper_cols=(7, 8), row_classes=classes, wrap_cols=(0,)))
    parts.append("</section>")
    return "".join(parts)


def handoff_row(method, start, stats, cam):
    """One method's figures for one next camera (a handoff report's methods.<m>.<camera>)."""
    s = stats if isinstance(stats, dict) else {}
    bias = pair(s.get("bias_px"))
    babs = math.hypot(*bias) if bias and None not in bias else None
    clean = s.get("clean") if isinstance(s.get("clean"), dict) else {}
    return [method, start, cam, fmt_int(s.get("n")), fmt(s.get("median_px")), fmt(s.get("p95_px")),
            fmt(s.get("max_px")), fmt_xy(bias), fmt(babs), fmt_pct(s.get("failure_rate")),
            fmt_pct(s.get("flagged_share")), fmt(clean.get("median_px")), fmt_pct(clean.get("failure_rate"))]


def section_handoff(rep):
    parts = ['<section id="handoff"><h2>Camera handoff</h2>',
             "<p>The target's image points in the current stereo pair are handed to the next pair. "
             "Error: predicted − true, in pixels of the next camera, over the targets that did "
             "not fail (a failure: status not ok or an error above 5 px; <i>flagged</i>: the "
             "failures the method itself reported). Two runs per handoff: the geometric handoff "
             "with the rig as calibrated, and every method starting from the paper's geometric "
             "error (<code>--perturb paper</code>: the next pair turned by the size of the "
             "reference-frame discrepancy the paper blames for its bias), to judge the "
             "refinements. <i>Clean</i>: textured targets away from occluding edges, the "
             "condition of the paper's ~1 px NCC figure.</p><dl class=\"methods\">"]
    for m, what in HANDOFF_METHODS.items():
        parts.append(f"<dt>{esc(m)}</dt><dd>{esc(what)}</dd>")
    parts.append("</dl>")
    headers = ["method", "starting from", "camera", "n", "median (px)", "p95 (px)", "max (px)", "bias dx / dy (px)",
               "|bias| (px)", "failures", "flagged", "clean median (px)", "clean failures"]
    for key, title in (("pn", "Pancam → Navcam (paper Figs. 5–6, bricks at ~6 m)"),
                       ("nh", "Navcam → Hazcam (paper Figs. 7–8, bricks at ~2 m)")):
        h = rep.handoff[key]
        parts.append(f'<div id="handoff-{key}-section"><h3>{esc(title)}</h3>')
        rows, classes = [], []
        cal = h["calibrated"]
        if cal is None:
            parts.append(rep.not_run(f"handoff-{key}/calibrated/report.json"))
        else:
            cams = cal.get("cameras") if isinstance(cal.get("cameras"), list) else \
                sorted(get(cal, "methods", "geometric") or {})
            for cam in cams:
                rows.append(handoff_row("geometric", "calibrated rig",
                                         get(cal, "methods", "geometric", cam), cam))
                classes.append("cal")
            for cam in cams:
                pc = get(cal, "methods", "geometric", cam, "against_person_clicks")
                if isinstance(pc, dict):
                    rows.append(handoff_row("geometric, against a person's clicks on the tapes (the paper's way)",
                                             "calibrated rig", pc, cam))
                    classes.append("cal")
        rep_m = h["methods"]
        if rep_m is None:
            parts.append(rep.not_run(f"handoff-{key}/report.json"))
        else:
            perturb = get(h["run"], "perturb")
            start = "paper's error" if perturb == "paper" else \
                ("calibrated rig" if perturb == "none" else f"perturb {perturb or '?'}")
            order = rep_m.get("methods_order") if isinstance(rep_m.get("methods_order"), list) else \
                sorted(rep_m.get("methods") or {})
            cams = rep_m.get("cameras") if isinstance(rep_m.get("cameras"), list) else []
            for m in order:
                for cam in cams:
                    rows.append(handoff_row(m, start, get(rep_m, "methods", m, cam), cam))
                    classes.append("")
        p = PAPER_HANDOFF[key]
        rows.append(["paper: geometric", "Rocky8 calibration", "left and right", "", "—", "—",
                     fmt(p["max_px"], 1), "—", f"~{fmt(p['bias_px'], 1)}", "", "", "", ""])
        classes.append("paper")
        if key == "nh":
            rows.append(["paper: NCC", "geometric", "", "", "", "", "", "", "", "", "",
                         f"~{fmt(PAPER_NCC_PX, 0)}", ""])
            classes.append("paper")
        parts.append(table(f"handoff-{key}", headers, rows,
                           caption=f"{title}: every method per next camera; paper: {p['note']}",
                           row_classes=classes))
        parts.append("</div>")
    parts.append("</section>")
    return "".join(parts)


def cell_value(key, value):
    """A generic value for the approach tables: metres shown in cm, numbers formatted."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if num(value) is not None:
        if isinstance(value, int):
            return str(value)
        if key.endswith("_m"):
            return fmt(100 * value, 2)
        return fmt(value)
    if isinstance(value, (list, tuple)):
        return ", ".join(cell_value(key, v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k} {cell_value(k, v)}" for k, v in value.items())
    return "—" if value is None else str(value)


def header_name(key):
    return key[:-2] + " (cm)" if key.endswith("_m") else key


def generic_table(table_id, data, caption):
    """A table from a list of objects or of rows, an object of objects, or an object of values."""
    if isinstance(data, list) and data and all(isinstance(r, dict) for r in data):
        keys = []
        for r in data:
            keys += [k for k in r if k not in keys]
        rows = [[cell_value(k, r.get(k)) for k in keys] for r in data]
        return table(table_id, [header_name(k) for k in keys], rows, caption=caption)
    if isinstance(data, list) and data and all(isinstance(r, list) for r in data):
        width = max(len(r) for r in data)
        head, body = (data[0], data[1:]) if all(isinstance(c, str) for c in data[0]) else ([], data)
        headers = [str(h) for h in head] + [""] * (width - len(head))
        rows = [[cell_value(str(h), v) for h, v in zip(headers, r)] + [""] * (width - len(r)) for r in body]
        return table(table_id, headers, rows, caption=caption)
    if isinstance(data, dict) and data and all(isinstance(v, dict) for v in data.values()):
        keys = []
        for v in data.values():
            keys += [k for k in v if k not in keys]
        rows = [[str(name)] + [cell_value(k, v.get(k)) for k in keys] for name, v in data.items()]
        return table(table_id, [""] + [header_name(k) for k in keys], rows, caption=caption)
    if isinstance(data, dict) and data:
        rows = [[header_name(str(k)), cell_value(str(k), v)] for k, v in data.items()]
        return table(table_id, ["", "value"], rows, caption=caption)
    text = json.dumps(data, indent=1)
    return (f"<p><b>{esc(caption)}</b> (not a table):</p>"
            f"<pre>{esc(text[:2000] + (' …' if len(text) > 2000 else ''))}</pre>")


def approach_table_i(r):
    """mastsim's Table I beside the paper's, from a report's table_i.{no_tracking, tracking}, or
    None when table_i has another shape."""
    nt, tr = get(r, "table_i", "no_tracking"), get(r, "table_i", "tracking")
    if not isinstance(nt, dict):
        return None
    chain = get(tr, "chain")
    first = chain.split("->")[0].strip().lower() if isinstance(chain, str) else None
    rows = []
    for name, spec, stereo, no_tracking, tracking in PAPER_TABLE_I:
        m = nt.get(name.lower()) if isinstance(nt.get(name.lower()), dict) else {}
        ours_tr = get(tr, "measured_3sigma_cm") if name.lower() == first else None
        rows.append([name, Raw(esc(spec)), fmt(stereo, 1),
                     NOT_RUN_CELL if not m else fmt(m.get("measured_start_fix_3sigma_cm"), 1),
                     NOT_RUN_CELL if not m else fmt(m.get("measured_no_tracking_3sigma_cm"), 1),
                     fmt(no_tracking, 1),
                     fmt(ours_tr, 1) if ours_tr is not None else "—",
                     fmt(tracking, 1), fmt_int(m.get("trials")) if m else ""])
    caption = ("Table I: target approach error at 1 m after 10 m, 3σ, cm. No tracking: the "
               "camera's stereo fix at the start, then 10 m on navigation alone. With tracking: "
               f"the chain {chain or '?'} with {get(tr, 'handoff') or '?'} handoffs (the paper's "
               "1.5 cm is that chain; its Navcam and Hazcam rows start tracking at those cameras)")
    return table("table-i", ["camera", "specification", "paper: stereo range error at 10 m",
                             "mastsim: start fix", "mastsim: no tracking", "paper: no tracking",
                             "mastsim: with tracking", "paper: ideal tracking", "trials"],
                 rows, caption=caption, paper_cols=(2, 5, 7))


def section_approach(rep):
    parts = ['<section id="approach"><h2>The 10 m approach: Table I</h2>',
             "<p>The paper's approach by Monte Carlo: the rover drives from 10 m to 1 m of the "
             "target with a drifting pose belief, points the active pair at it, tracks it (Pancam, "
             "handoff to Navcam at ~6 m, to Hazcam at ~2 m); the final error is the target's "
             "estimated position against truth. Beside it, the paper's Table I (theoretical, "
             "3σ, cm).</p>"]
    r = rep.approach
    if r is None:
        parts.append(rep.not_run("approach/report.json"))
    else:
        trials = r.get("trials")
        n = len(trials) if isinstance(trials, list) else get(r, "summary", "trials")
        parts.append(f"<p>{esc(fmt_int(n) if n is not None else '?')} trials; rig "
                     f"{esc(r.get('rig', '?'))}, noise {esc(r.get('noise', '?'))}, ablation "
                     f"{esc(r.get('ablation', '?'))}, {esc(r.get('spp', '?'))} spp.</p>")
        s = r.get("summary") if isinstance(r.get("summary"), dict) else {}

        def cm(key):
            return "—" if num(s.get(key)) is None else fmt(100 * num(s[key]), 2)
        paper_tr = fmt(PAPER_TABLE_I[0][4], 1)
        goal = get(r, "table_i", "tracking", "goal_cm")
        srows = [["final error, mean (cm)", cm("final_error_mean_m"), ""],
                 ["final error, σ (cm)", cm("final_error_sigma_m"), ""],
                 ["final error, 3σ (cm" + (f"; mastsim's goal {fmt(goal, 1)})" if num(goal) is not None
                                          else ")"), cm("final_error_3sigma_m"), paper_tr]]
        if num(s.get("final_error_max_m")) is not None:
            srows.append(["final error, max (cm)", cm("final_error_max_m"), ""])
        steps, within = s.get("steps"), s.get("steps_within_1px")
        share = f" ({fmt_pct(within / steps)})" if isinstance(within, int) and isinstance(steps, int) \
            and steps > 0 else ""
        srows += [["tracked steps", fmt_int(steps), ""],
                  ["steps within 1 px of truth", fmt_int(within) + share, ""],
                  ["target lost, flagged by the tracker", fmt_int(s.get("lost_flagged")), ""],
                  ["target lost, not flagged", fmt_int(s.get("lost_unflagged")), ""]]
        pe = s.get("pixel_error_px")
        if isinstance(pe, dict):
            srows.append(["tracking error median / p95 / max (px)",
                          f"{fmt(pe.get('median'))} / {fmt(pe.get('p95'))} / {fmt(pe.get('max'))}", ""])
        handoffs = s.get("handoffs") if isinstance(s.get("handoffs"), dict) else {}
        for name, h in handoffs.items():
            srows.append([f"handoff {name}: max px, geometric / refined",
                          f"{fmt(get(h, 'geometric_px', 'max'))} / {fmt(get(h, 'handed_px', 'max'))}",
                          f"max {fmt(PAPER_HANDOFF['pn' if name.startswith('pancam') else 'nh']['max_px'], 1)}"
                          " (geometric)" if name.startswith(("pancam", "navcam")) else ""])
        parts.append(table("approach-summary", ["", "mastsim", "paper"], srows,
                           caption="approach/report.json: summary", paper_cols=(2,)))
        combined = approach_table_i(r)  # the paper's Table I in it
        if combined is not None:
            return "".join(parts) + combined + "</section>"
        if r.get("table_i") is None:
            parts.append(not_run("table_i in approach/report.json"))
        else:
            parts.append(generic_table("table-i", r.get("table_i"), "mastsim's Table I (approach/report.json)"))
    prow = [[c, Raw(esc(spec)), fmt(a, 1), fmt(b, 1), fmt(t, 1)] for c, spec, a, b, t in PAPER_TABLE_I]
    parts.append(table("table-i-paper", ["camera", "specification", "stereo range error at 10 m",
                                         "approach error, no tracking (2 % navigation error)",
                                         "approach error, ideal tracking and handoff"],
                       prow, caption="The paper's Table I (3σ, cm)", paper_cols=(2, 3, 4)))
    parts.append("</section>")
    return "".join(parts)


def section_plots(rep):
    groups = []

    def add(title, items):
        figs = "".join(figure(rep.path(*p), cap, rep.root) for p, cap in items)
        slug = "plots-" + re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
        groups.append(f'<div id="{slug}"><h3>{esc(title)}</h3>'
                      + (f'<div class="grid2">{figs}</div>' if figs else not_run(title)) + "</div>")

    add("Camera calibration residuals",
        [(("calibration", f"residuals_{c}.png"), f"{c}: camera-calibration residuals.") for c in CAMERAS])
    add("Mast calibration residuals, 6 and 4 parameters",
        [((d, f"mast_residuals_{c}.png"), f"{c}, {n} parameters.")
         for c in CAMERAS[:4] for d, n in (("calibration", 6), ("calibration-4", 4))])
    add("Pointing landing errors",
        [(("pointing", "landing_errors.png"), "True rig, exact correspondence."),
         (("pointing-cal", "landing_errors.png"), "Calibrated rig, matched correspondence.")])
    for key, title in (("pn", "Pancam → Navcam"), ("nh", "Navcam → Hazcam")):
        d = f"handoff-{key}"
        order = get(rep.handoff[key]["methods"], "methods_order") or list(HANDOFF_METHODS)
        cams = get(rep.handoff[key]["methods"], "cameras") or []
        items = [((d, "calibrated", "errors_geometric.png"), "geometric, calibrated rig: dx, dy per target "
                  "(as the paper's Figs. 6 and 8).")]
        items += [((d, f"errors_{m}.png"), f"{m} from the paper's geometric error.")
                  for m in order if isinstance(m, str)]
        items += [((d, f"precision_{c}.png"), f"{c}: share of targets within t px, every method.")
                  for c in cams if isinstance(c, str)]
        add(f"Handoff {title}", items)
    if rep.approach is not None:
        known = {"trajectory.png": "Top view of the drives: true and believed rover positions.",
                 "pixel_error.png": "Tracked pixel minus the truth's projection against range, per camera.",
                 "final_error.png": "Final target error at 1 m, with tracking.",
                 "final_error_no_tracking.png": "Final error without tracking: the start fix, dead-reckoned.",
                 "thumbnails.png": "The tracked target along the way."}
        names = [os.path.basename(p) for p in glob.glob(rep.path("approach", "*.png"))]
        names = [n for n in known if n in names] + sorted(set(names) - set(known))
        add("Approach", [(("approach", n), known.get(n, n)) for n in names])
    return '<section id="plots"><h2>Plots</h2>' + "".join(groups) + "</section>"


CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d232a;
       margin: 0; background: #f6f7f9; }
main { max-width: 1280px; margin: 0 auto; padding: 1.5em 2em 4em; background: #fff; }
h1 { font-size: 1.7em; margin: 0.2em 0; } h2 { border-bottom: 2px solid #d5dae1; padding-bottom: 0.2em;
     margin-top: 2em; } h3 { margin-top: 1.6em; }
nav { font-size: 0.95em; margin: 0.8em 0 1.2em; } nav a { margin-right: 1.1em; }
a { color: #1f5fa8; text-decoration: none; } a:hover { text-decoration: underline; }
table { border-collapse: collapse; margin: 0.8em 0 1.2em; font-size: 0.9em; }
caption { caption-side: top; text-align: left; font-weight: 600; padding-bottom: 0.3em; }
th, td { border: 1px solid #d5dae1; padding: 0.25em 0.6em; vertical-align: top; }
th { background: #eef1f5; text-align: left; }
td { white-space: nowrap; } td.wrap { white-space: normal; min-width: 12em; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th.paper, td.paper, tr.paper td { background: #fff6e0; }
tr.cal td { background: #eef7ee; }
.notrun { color: #8a8f98; font-style: italic; } td .notrun { white-space: nowrap; }
.path { color: #6b717a; font-family: ui-monospace, monospace; font-size: 0.85em; }
figure { margin: 0; } figure img { max-width: 100%; height: auto; border: 1px solid #d5dae1; }
figcaption { font-size: 0.85em; color: #444; margin-top: 0.2em; }
.grid2 { display: grid; grid-template-columns: repeat(2, minmax(0, 1fr)); gap: 1em; }
.grid3 { display: grid; grid-template-columns: repeat(3, minmax(0, 1fr)); gap: 1em; margin: 1em 0; }
dl.methods { display: grid; grid-template-columns: max-content auto; gap: 0.1em 1em; font-size: 0.9em; }
dl.methods dt { font-family: ui-monospace, monospace; } dl.methods dd { margin: 0; }
code { font-size: 0.9em; }
"""

SECTIONS = [
    ("at-a-glance", "At a glance", section_glance),
    ("simulated", "What was simulated", section_simulated),
    ("camera-calibration", "Camera calibration", section_camera_calibration),
    ("mast-calibration", "Table V", section_mast),
    ("pointing", "Table VI", section_pointing),
    ("handoff", "Handoff", section_handoff),
    ("approach", "Approach (Table I)", section_approach),
    ("plots", "Plots", section_plots),
]


def render(root, strict=False):
    """The whole page for the demo outputs under root. Raises on a section error if strict."""
    rep = Report(root)
    body = []
    for sid, title, fn in SECTIONS:
        try:
            body.append(fn(rep))
        except Exception as e:  # one bad input must not cost the whole page
            if strict:
                raise
            print(f"demo_report: section {sid}: {type(e).__name__}: {e}", file=sys.stderr)
            body.append(f'<section id="{sid}"><h2>{esc(title)}</h2>'
                        + not_run(f"could not be rendered ({type(e).__name__}: {e})") + "</section>")
    nav = "".join(f'<a href="#{sid}">{esc(title)}</a>' for sid, title, _ in SECTIONS)
    software = rep.software()
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        "<title>mastsim demo report</title><style>" + CSS + "</style></head><body><main>"
        "<h1>mastsim demo report</h1>"
        "<p>Synthetic images of a Rocky8-like rover's mast and body cameras, after Kim, Ansar and "
        "Steele, <i>Rover mast calibration, exact camera pointing, and camera handoff for visual "
        "target tracking</i>. Everything below comes from <code>make demo</code>'s outputs in "
        f"<span class=\"path\">{esc(os.path.abspath(root))}</span>"
        + (f" ({esc(software)})" if software else "") + ". "
        "Paper figures are shaded.</p><nav>" + nav + "</nav>"
        + "".join(body) + "</main></body></html>\n")


def write_atomically(path, text):
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".report.", suffix=".html.tmp", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Write OUT_DIR/report.html: the demo's results on one self-contained page.",
        epilog="example: scripts/demo_report.py out/demo")
    parser.add_argument("out_dir", metavar="OUT_DIR", help="the demo's output folder (out/demo)")
    parser.add_argument("--strict", action="store_true",
                        help="fail (exit 1) when a section cannot be rendered, instead of a notice")
    args = parser.parse_args(argv)
    if not os.path.isdir(args.out_dir):
        print(f"demo_report: {args.out_dir}: not a directory", file=sys.stderr)
        return 2
    try:
        page = render(args.out_dir, strict=args.strict)
        out = os.path.join(args.out_dir, "report.html")
        write_atomically(out, page)
    except Exception as e:
        print(f"demo_report: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
