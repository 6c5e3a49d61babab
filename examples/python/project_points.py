#!/usr/bin/python3
"""A notebook-style tour of the mastsim module: read a flight model, project a grid of points with
its Jacobian, unproject pixels, move the model into another frame, linearise and rectify a pair,
and write a model that mrcal reads.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/project_points.py
"""
import os
import tempfile

import numpy as np

import mastsim

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
models = os.path.join(ROOT, 'data', 'flight-models')

left = mastsim.read_model(os.path.join(models, 'k10_black_left.cahvor'))
right = mastsim.read_model(os.path.join(models, 'k10_black_right.cahvor'))
print(left, 'C =', left.c, 'A =', left.a)

# A 5 x 5 grid of points 3 m out along the optical axis (points are in the model's frame), and one
# point behind the camera, which has no image: its row is NaN and its mask entry False.
u, v = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-0.8, 0.8, 5))
axis = left.a / np.linalg.norm(left.a)
side = np.cross(axis, [0, 0, 1.0])
side /= np.linalg.norm(side)
up = np.cross(side, axis)
points = left.c + 3 * axis + u.reshape(-1, 1) * side + v.reshape(-1, 1) * up
points = np.vstack((points, left.c - axis))
uv, J, seen = left.project(points, jacobian=True, return_mask=True)
print('projected', len(points), 'points;', seen.sum(), 'have an image point; the last row is', uv[-1])
print('d(uv)/d(point) at the grid centre (px/m):\n', J[12])

# Each pixel's ray: origin and unit direction, in the model's frame. Out along it and back again.
o, d = left.unproject(uv[seen])
back = left.project(o + 3.0 * d)
print('unproject -> project round trip: max', np.abs(back - uv[seen]).max(), 'px')

# The model in a frame 1.2 m lower and turned 10 degrees about z: the same points moved with it keep
# their pixels.
half = np.radians(10) / 2
quat = np.array([np.cos(half), 0, 0, np.sin(half)])  # w x y z
R = np.array([[np.cos(2 * half), -np.sin(2 * half), 0], [np.sin(2 * half), np.cos(2 * half), 0], [0, 0, 1]])
t = np.array([0, 0, -1.2])
moved = left.move(quat, t)
print('moved model keeps the pixels: max', np.nanmax(np.abs(moved.project(points @ R.T + t) - uv)), 'px')

# A pinhole (CAHV) approximation, and the stereo pair rectified to shared A, H, V.
linear = left.linearize()
rect_left, rect_right = mastsim.rectify(left, right)
p = points[:25]
print('linearised:', linear, '; rectified rows differ by at most',
      np.abs(rect_left.project(p)[:, 1] - rect_right.project(p)[:, 1]).max(), 'px')

# Bad input raises mastsim.InputError (a ValueError) with the CLI's one-line message.
try:
    mastsim.parse_model('Model = CAHV = perspective, linear\nC = 0 0 0\nA = 1 0 0\nH = 0 1 0\nV = 0 0 x\n',
                        'my cell')
except mastsim.InputError as e:
    print('InputError:', e, '(line {}, field {})'.format(e.line, e.field))

with tempfile.TemporaryDirectory() as tmp:
    path = os.path.join(tmp, 'moved' + moved.extension)
    mastsim.write_model(moved, path, comment='moved by examples/python/project_points.py')
    print('wrote', os.path.basename(path), '; reads back identical:', mastsim.read_model(path).format() == moved.format())
    try:
        import mrcal
        print('mrcal reads it as', mrcal.cameramodel(path).intrinsics()[0])
    except ImportError:
        pass
