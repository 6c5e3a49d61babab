#!/usr/bin/env python3
"""`pip install .` works with Debian's tools: a virtual environment that sees the system's numpy
(python3 -m venv --system-site-packages), `pip install --no-build-isolation` of the repository
(pyproject.toml, setup.py), then, outside the repository and without PYTHONPATH, `import mastsim`
comes from the environment, projects a point as the build's module does, and loads the
OpenImageIO module installed beside it (not the build tree's).

    pip_install_test.py --source REPO --build BUILD_DIR

MASTSIM_BUILD_DIR=BUILD_DIR makes setup.py reuse the build folder CTest runs in (already built),
so the test takes seconds; a user's `pip install .` builds in build-pip/.
"""
import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHECK = r"""
import os, sys
import numpy as np
import mastsim
print("module", mastsim.__file__)
assert mastsim.__file__.startswith(sys.prefix), (mastsim.__file__, sys.prefix)
m = mastsim.read_model(sys.argv[1])
print("project", m.project(np.array([[0.5, 0.2, 4.0]]))[0].tolist())
import cv2
cv2.imwrite("t.png", (np.arange(12).reshape(3, 4) * 20).astype(np.uint8))
assert mastsim.read_image("t.png").tolist() == [[0, 20, 40, 60], [80, 100, 120, 140], [160, 180, 200, 220]]
oiio = [l.split()[-1] for l in open("/proc/self/maps") if "libmastsim_oiio.so" in l]
print("oiio", oiio[:1])
assert oiio and oiio[0].startswith(sys.prefix), oiio
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--source", required=True)
    ap.add_argument("--build", required=True)
    a = ap.parse_args()
    model = str(Path(a.source) / "tests" / "data" / "good_models" / "example.cahvor")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", str(venv)], check=True, env=env)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "--no-build-isolation", "--no-deps", "--no-index",
                        a.source], check=True, cwd=tmp, env={**env, "MASTSIM_BUILD_DIR": a.build})
        got = subprocess.run([str(venv / "bin" / "python"), "-c", CHECK, model], cwd=tmp, env=env,
                             capture_output=True, text=True)
        print(got.stdout, got.stderr, sep="")
        if got.returncode != 0:
            print("FAIL: the installed module")
            return 1
        # The same pixel as the build's module (PYTHONPATH=build/python): one library, two installs.
        ref = subprocess.run(["/usr/bin/python3", "-c",
                              "import sys, numpy as np, mastsim; print('project', mastsim.read_model(sys.argv[1])"
                              ".project(np.array([[0.5, 0.2, 4.0]]))[0].tolist())", model],
                             env={**env, "PYTHONPATH": str(Path(a.build) / "python")}, capture_output=True, text=True)
        line = [x for x in got.stdout.splitlines() if x.startswith("project")]
        if ref.stdout.strip() != line[0]:
            print("FAIL: installed", line, "build", ref.stdout, ref.stderr)
            return 1
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
