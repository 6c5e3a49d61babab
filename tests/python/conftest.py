"""Shared fixtures of the Python module's tests (run by CTest: tests/CMakeLists.txt, test `python`).

CTest sets PYTHONPATH to the build's python folder (where `mastsim` is built) and MASTSIM_EXE to
the CLI it compares with. By hand, from the repository root after `make build`:

    PYTHONPATH=build/python MASTSIM_EXE=build/mastsim /usr/bin/python3 -m pytest tests/python
"""
import os
import subprocess

import numpy as np
import pytest

import mastsim

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
FLIGHT_DIR = os.path.join(ROOT, 'data', 'flight-models')
FLIGHT_MODELS = sorted(f for f in os.listdir(FLIGHT_DIR) if f.endswith(('.cahvor', '.cahvore')))


@pytest.fixture(scope='session')
def mastsim_exe():
    exe = os.environ.get('MASTSIM_EXE', os.path.join(ROOT, 'build', 'mastsim'))
    assert os.path.isfile(exe) and os.access(exe, os.X_OK), 'the mastsim CLI is not at ' + exe
    return exe


def cli(exe, args, stdin=''):
    """Runs `mastsim ARGS`; returns (exit status, stdout, stderr)."""
    r = subprocess.run([exe] + args, input=stdin, capture_output=True, text=True, timeout=120)
    return r.returncode, r.stdout, r.stderr


def flight_path(name):
    return os.path.join(FLIGHT_DIR, name)


def image_points(model, rng, n, ranges=(0.5, 50.0), margin=0.0):
    """n points in the model's frame that see pixels spread over the image (and `margin` px beyond
    its edges), at log-uniform ranges: the unprojected rays of uniform pixels, gone out along.
    Returns (pixels, points, mask of the rows that unprojected)."""
    w, h = (model.width, model.height) if model.width else (1024, 1024)
    q = np.column_stack((rng.uniform(-0.5 - margin, w - 0.5 + margin, n),
                         rng.uniform(-0.5 - margin, h - 0.5 + margin, n)))
    o, d, ok = model.unproject(q, return_mask=True)
    r = np.exp(rng.uniform(np.log(ranges[0]), np.log(ranges[1]), n))
    return q, o + d * r[:, None], ok
