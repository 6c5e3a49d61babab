#!/usr/bin/python3
"""Projecting 1e6 points from Python: mastsim's CameraModel.project beside mrcal.project on the same
points, as JSON on stdout. A benchmark, not a test (no timing is asserted anywhere).

    PYTHONPATH=build/python /usr/bin/python3 bench/python/bench_project.py [--points N] [MODEL ...]

For each model (default: a CAHVOR and a CAHVORE flight model of data/flight-models/) the points
are the rays of uniform pixels of its image at log-uniform ranges of 0.5-50 m, in the model's frame.
mastsim projects them from that frame, with every core and then with one thread. mrcal gets the same
model through its own .cahvor reader (mrcal.cameramodel; a CAHVORE type 1 or 2 written by
mastsim as the equivalent type 3 first, which is what mrcal 2.2 reads), and is timed both for its lens model
alone, mrcal.project(p_cam, lensmodel, intrinsics) with p_cam = the points moved into its camera
frame beforehand, and for the whole projection from the model's frame, transform_point_rt and then
project (what mastsim's one call does). Each time is the median of --repeat runs after a warm-up.
The ratios are mrcal's time over mastsim's (above 1: mastsim faster).
"""
import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time

import numpy as np
import mrcal
import mrcal.cahvor

import mastsim

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
DEFAULT_MODELS = [os.path.join(ROOT, 'data', 'flight-models', f)
                  for f in ('k10_black_left.cahvor', 'm2020_navcam_left_sol670.cahvore')]


def median_ms(fn, repeat):
    fn()  # warm-up: page faults of the output, lazy initialisation
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def bench_model(path, n, repeat):
    model = mastsim.read_model(path)
    rng = np.random.default_rng(1)
    q = np.column_stack((rng.uniform(-0.5, model.width - 0.5, n), rng.uniform(-0.5, model.height - 0.5, n)))
    o, d, ok = model.unproject(q, return_mask=True)
    p = np.ascontiguousarray((o + d * np.exp(rng.uniform(np.log(0.5), np.log(50), n))[:, None])[ok])
    # Rays that do not unproject (a fish-eye's corners) are replaced by more of the others: exactly n points.
    p = np.ascontiguousarray(p[np.arange(n) % len(p)])
    out = {'model': os.path.relpath(path, ROOT) if path.startswith(ROOT) else path,
           'kind': model.kind, 'points': n, 'repeat': repeat}

    mastsim.set_threads(0)
    out['mastsim_threads'] = mastsim.threads()
    out['mastsim_ms'] = median_ms(lambda: model.project(p), repeat)
    mastsim.set_threads(1)
    out['mastsim_1_thread_ms'] = median_ms(lambda: model.project(p), repeat)
    mastsim.set_threads(0)

    if path.endswith('.cahvor'):
        cm = mrcal.cameramodel(path)
    else:
        # mrcal 2.2 reads CAHVORE only as type 3 ("CAHVORE3,L = general"): the same model so written.
        with tempfile.TemporaryDirectory() as tmp:
            copy = os.path.join(tmp, 'model.cahvore')
            mastsim.write_model(model, copy, mrcal22=True)
            cm = mrcal.cahvor.read(copy)
    lensmodel, intrinsics = cm.intrinsics()
    rt = cm.extrinsics_rt_fromref()
    pcam = np.ascontiguousarray(mrcal.transform_point_rt(rt, p))
    out['mrcal_lensmodel'] = lensmodel
    try:
        out['mrcal_project_ms'] = median_ms(lambda: mrcal.project(pcam, lensmodel, intrinsics), repeat)
        out['mrcal_transform_and_project_ms'] = median_ms(
            lambda: mrcal.project(mrcal.transform_point_rt(rt, p), lensmodel, intrinsics), repeat)
        q_ms, q_mr = model.project(p), mrcal.project(pcam, lensmodel, intrinsics)
        out['max_abs_difference_px'] = float(np.nanmax(np.abs(q_ms - q_mr)))
    except Exception as e:  # mrcal 2.2 refuses a whole CAHVORE call if one point is out of its bounds
        out['mrcal_error'] = str(e).splitlines()[0] if str(e) else type(e).__name__
        out['mrcal_project_ms'] = out['mrcal_transform_and_project_ms'] = None
    for key, ref in (('ratio_mrcal_project_over_mastsim', 'mrcal_project_ms'),
                     ('ratio_mrcal_transform_and_project_over_mastsim', 'mrcal_transform_and_project_ms')):
        out[key] = out[ref] / out['mastsim_ms'] if out[ref] else None
    out['ratio_mrcal_project_over_mastsim_1_thread'] = (
        out['mrcal_project_ms'] / out['mastsim_1_thread_ms'] if out['mrcal_project_ms'] else None)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('models', nargs='*', default=DEFAULT_MODELS, help='JPL model files')
    ap.add_argument('--points', type=int, default=1_000_000)
    ap.add_argument('--repeat', type=int, default=7)
    args = ap.parse_args()
    result = {
        'machine': {'cpu': platform.processor() or platform.machine(), 'cores': os.cpu_count(),
                    'load_average_1min': os.getloadavg()[0], 'python': platform.python_version(),
                    'numpy': np.__version__, 'mastsim': mastsim.__version__},
        'runs': [bench_model(os.path.abspath(m), args.points, args.repeat) for m in args.models],
    }
    json.dump(result, sys.stdout, indent=2)
    print()


if __name__ == '__main__':
    main()
