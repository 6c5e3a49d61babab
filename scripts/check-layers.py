#!/usr/bin/env python3
"""The architecture rule (docs/architecture.md): a folder includes only the
folders below it. In particular the solvers (calib, pointing, match, handoff, tracking) never
include the renderer, the scenes or the harness, so the same code runs on real rover data.
And the installed package's rule (cmake/package.cmake): a public header never includes an
internal one (a header whose first lines say "// Internal to <folder>/"), which is not installed.

Usage: check-layers.py --root DIR        exit 1 listing every violation (file:line: include)
       check-layers.py --self-test       shows it catching a deliberate violation
"""
import argparse
import os
import re
import sys
import tempfile

# What each folder may include (besides itself), as in the layer table.
ALLOWED = {
    "core": set(),
    "geometry": {"core"},
    "camera": {"core", "geometry"},
    "rover": {"core", "geometry", "camera"},
    "io": {"core", "geometry", "camera", "rover"},
    "scenes": {"core", "geometry", "camera", "rover", "io"},
    "render": {"core", "geometry", "camera", "rover", "io", "scenes"},
    "match": {"core", "geometry", "camera"},
    "calib": {"core", "geometry", "camera", "rover", "io"},
    "pointing": {"core", "geometry", "camera", "rover"},
    "handoff": {"core", "geometry", "camera", "rover", "io", "match", "pointing"},
    "tracking": {"core", "geometry", "camera", "rover", "io", "match", "pointing", "handoff"},
    "testing": {"core", "geometry", "camera", "rover", "io", "scenes", "render"},
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([a-z_]+)/')
HEADER_INCLUDE = re.compile(r'^\s*#\s*include\s+"([a-z_]+/[A-Za-z0-9_.]+)"')


def internal(path):
    """True for a header marked "// Internal to <folder>/" in its first four lines."""
    with open(path, encoding="utf-8", errors="replace") as fh:
        return any("// Internal to " in line for line in fh.readlines()[:4])


def violations(root):
    out = []
    for folder, allowed in ALLOWED.items():
        d = os.path.join(root, folder)
        if not os.path.isdir(d):
            continue
        for dirpath, _, files in os.walk(d):
            for f in sorted(files):
                if not f.endswith((".cpp", ".hpp", ".h")):
                    continue
                path = os.path.join(dirpath, f)
                with open(path, encoding="utf-8", errors="replace") as fh:
                    for n, line in enumerate(fh, 1):
                        m = INCLUDE.match(line)
                        if m and m.group(1) != folder and m.group(1) not in allowed and m.group(1) in ALLOWED.keys() | {"harness", "cli"}:
                            out.append(f"{os.path.relpath(path, root)}:{n}: {folder}/ may not include {m.group(1)}/ ({line.strip()})")
                        h = HEADER_INCLUDE.match(line)
                        if h and f.endswith(".hpp") and not internal(path):
                            target = os.path.join(root, h.group(1))
                            if os.path.isfile(target) and internal(target):
                                out.append(f"{os.path.relpath(path, root)}:{n}: public header includes the internal {h.group(1)}")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--root")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()
    if a.self_test:
        with tempfile.TemporaryDirectory() as t:
            os.makedirs(os.path.join(t, "handoff"))
            with open(os.path.join(t, "handoff", "bad.cpp"), "w") as f:
                f.write('#include "camera/camera_model.hpp"\n#include "render/renderer.hpp"\n')
            os.makedirs(os.path.join(t, "calib"))
            with open(os.path.join(t, "calib", "inner.hpp"), "w") as f:
                f.write('#pragma once\n// Internal to calib/: a detail.\n')
            with open(os.path.join(t, "calib", "api.hpp"), "w") as f:
                f.write('#pragma once\n#include "calib/inner.hpp"\n')
            v = violations(t)
            if len(v) != 2 or not any("render/" in x for x in v) or not any("internal calib/inner.hpp" in x for x in v):
                print("self-test failed:", v)
                return 1
        print("self-test: a handoff file including render/ and a public header including an internal one are caught")
        return 0
    v = violations(a.root)
    for x in v:
        print(x)
    if v:
        print(f"{len(v)} layer violation(s)")
        return 1
    print("layers: every include follows the layer table")
    return 0


if __name__ == "__main__":
    sys.exit(main())
