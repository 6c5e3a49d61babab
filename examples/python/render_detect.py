#!/usr/bin/python3
"""A notebook-style example: render a Navcam view of the default scene's centre board, detect its
dot grid with OpenCV, and compare the detections with the renderer's truth.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/render_detect.py [--out DIR]

With --out (and matplotlib installed) it also writes DIR/residuals.png: the view with each dot's
residual (detected - truth) drawn 200 times enlarged, and DIR/view.png, the image alone.
"""
import argparse
import os

import cv2
import numpy as np

import mastsim

ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
ap.add_argument('--out', help='folder for residuals.png and view.png')
ap.add_argument('--spp', type=int, default=4, help='samples per pixel (default 4)')
args = ap.parse_args()

scene = mastsim.Scene()  # the embedded default scene (docs/scene.md)
camera, pan, tilt = 'navcam_left', 0.0, -0.35

# Where the board is: its dot centres (site frame) through the camera's full-frame model at these
# joints; then a window around them, so only that part of the frame is rendered.
features = scene.features()
dots = features[np.char.startswith(features['id'], 'inner_centre/dot/')]
full = scene.model(camera, pan, tilt)
uv = full.project(dots['xyz'])
lo, hi = np.floor(uv.min(axis=0)) - 40, np.ceil(uv.max(axis=0)) + 40
x0, y0 = int(max(lo[0], 0)), int(max(lo[1], 0))
w, h = int(min(hi[0], full.width) - x0), int(min(hi[1], full.height) - y0)
view = scene.render(camera, pan, tilt, window=(x0, y0, w, h), spp=args.spp)
image = view['image']
print('rendered {} x {} window at ({}, {}), {}-bit, exposure {:.3g}'.format(w, h, x0, y0, view['bits'], view['exposure']))

# Truth in the window's own pixel coordinates (the view's model is the window's).
truth = view['truth']
truth = truth[np.char.startswith(truth['id'], 'inner_centre/dot/') & truth['visible']]
print(len(truth), 'board dots visible in truth')

# OpenCV: dark dots on a light board, a 10 x 10 symmetric grid.
img8 = (image.astype(np.float64) * (255.0 / (2 ** view['bits'] - 1))).round().astype(np.uint8)
found, centres = cv2.findCirclesGrid(img8, (10, 10), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
if not found:
    raise SystemExit('OpenCV did not find the 10 x 10 dot grid')
centres = centres.reshape(-1, 2).astype(np.float64)

# Match each detection to the nearest true dot; residual = detected - truth.
d = np.linalg.norm(centres[:, None, :] - truth['uv'][None, :, :], axis=2)
nearest = np.argmin(d, axis=1)
residual = centres - truth['uv'][nearest]
assert len(set(nearest)) == len(centres), 'two detections matched one dot'
rms = float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))
print('OpenCV found {} dots; residual vs truth: RMS {:.3f} px, max {:.3f} px'.format(
    len(centres), rms, float(np.max(np.linalg.norm(residual, axis=1)))))
print('mean residual (x, y): ({:+.3f}, {:+.3f}) px'.format(*residual.mean(axis=0)))

if args.out:
    os.makedirs(args.out, exist_ok=True)
    cv2.imwrite(os.path.join(args.out, 'view.png'), img8)
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
    except ImportError:
        print('matplotlib not installed: no residuals.png')
    else:
        fig, ax = plt.subplots(figsize=(8, 8 * h / w))
        ax.imshow(img8, cmap='gray')
        t = truth['uv'][nearest]
        ax.quiver(t[:, 0], t[:, 1], residual[:, 0], residual[:, 1], color='red', angles='xy',
                  scale_units='xy', scale=1 / 200)
        ax.set_title('detected - truth, x200 (RMS {:.3f} px)'.format(rms))
        fig.savefig(os.path.join(args.out, 'residuals.png'), dpi=100)
        print('wrote', os.path.join(args.out, 'residuals.png'))
