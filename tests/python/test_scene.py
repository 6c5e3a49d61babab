"""mastsim.Scene from Python: the rig's true models against `mastsim rig model`, rendered views
against `mastsim render`'s files, truth against the view's own model, and the GIL released."""
import json
import os
import threading

import cv2
import numpy as np
import pytest

import mastsim
from conftest import cli


@pytest.fixture(scope='module')
def scene():
    return mastsim.Scene()


POSES = [('navcam_left', 0.3, -0.4), ('pancam_right', -1.1, 0.2), ('hazcam_left', 0.5, -0.3)]


@pytest.mark.parametrize('camera,pan,tilt', POSES)
@pytest.mark.parametrize('frame', ['site', 'rover', 'masthead'])
def test_rig_model_matches_cli(mastsim_exe, scene, camera, pan, tilt, frame):
    args = ['rig', 'model', '--camera', camera, '--pan', repr(pan), '--tilt', repr(tilt), '--frame', frame]
    status, out, err = cli(mastsim_exe, args)
    if camera.startswith('hazcam') and frame == 'masthead':
        # A body camera has no masthead-frame model: the same one-line message as the CLI's.
        assert status == 2
        with pytest.raises(mastsim.InputError) as info:
            scene.model(camera, pan, tilt, frame=frame)
        assert 'mastsim: ' + str(info.value) + '\n' == err
        return
    assert status == 0, err
    # The CLI's text reads back to exactly the module's model (shortest round-trip decimals).
    assert mastsim.parse_model(out, 'cli').format() == scene.model(camera, pan, tilt, frame=frame).format()


def test_rig_model_at_another_rover_pose(scene):
    R0, t0 = scene.site_from_rover
    same = scene.model('navcam_left', 0.2, -0.5, site_from_rover=(R0, t0))
    assert same.format() == scene.model('navcam_left', 0.2, -0.5).format()
    # The rover 10 m north-east, turned 30 degrees about z (down): a point fixed to the rover keeps
    # its pixel (to the rounding of the moved vectors: 1e-9 px).
    a = np.radians(30)
    quat = [np.cos(a / 2), 0, 0, np.sin(a / 2)]
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    t = np.array([10.0, 10.0, -0.2])
    posed = scene.model('navcam_left', 0.2, -0.5, site_from_rover=(quat, t))
    in_rover = scene.model('navcam_left', 0.2, -0.5, frame='rover')
    p_rover = in_rover.c + 4 * in_rover.a + np.array([[0.3, -0.2, 0.1], [-0.5, 0.4, 0.2]])
    np.testing.assert_allclose(posed.project(p_rover @ R.T + t), in_rover.project(p_rover), rtol=0, atol=1e-9)
    with pytest.raises(ValueError):
        scene.model('no_such_camera')


def read_cli_view(folder):
    image = cv2.imread(os.path.join(folder, 'image.png'), cv2.IMREAD_UNCHANGED)
    ids = cv2.imread(os.path.join(folder, 'ids.png'), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(os.path.join(folder, 'depth.exr'), cv2.IMREAD_UNCHANGED)
    with open(os.path.join(folder, 'truth.json')) as f:
        truth = json.load(f)
    model = [n for n in os.listdir(folder) if n.startswith('camera.')]
    return image, ids, depth, truth, mastsim.read_model(os.path.join(folder, model[0]))


# Views whose Embree world `mastsim render` and mastsim.Scene build about the same origin (the
# camera's centre at pan 0, tilt 0: Scene keeps one world per camera, the CLI builds one about the
# rendered camera's centre), so the renders are the same arithmetic: the same bytes. A mast camera
# at other joints has its world origin elsewhere, and float rounding of the geometry then flips a few
# edge pixels (about 1e-4 of the frame): that case is compared on the truth only.
SAME_WORLD = [('navcam_left', 0.0, 0.0), ('hazcam_left', 0.4, -0.2)]


@pytest.mark.parametrize('camera,pan,tilt', SAME_WORLD)
def test_render_matches_cli_files(mastsim_exe, scene, tmp_path, camera, pan, tilt):
    out = str(tmp_path / 'view')
    status, _, err = cli(mastsim_exe, ['render', '--camera', camera, '--pan', repr(pan), '--tilt', repr(tilt),
                                       '--spp', '1', '--exposure', '0.6', '--out', out])
    assert status == 0, err
    image, ids, depth, truth, model = read_cli_view(out)
    v = scene.render(camera, pan, tilt, spp=1)
    assert v['image'].dtype == np.uint16 and v['depth'].dtype == np.float32 and v['ids'].dtype == np.uint16
    assert v['image'].shape == (model.height, model.width) == image.shape
    assert v['model'].format() == model.format()
    np.testing.assert_array_equal(v['image'], image)
    np.testing.assert_array_equal(v['ids'], ids)
    np.testing.assert_array_equal(v['depth'], depth)
    features = truth['features']
    tr = v['truth']
    assert list(tr['id']) == [f['id'] for f in features]
    for key in ('in_frame', 'visible'):
        np.testing.assert_array_equal(tr[key], [f[key] for f in features])
    uv = np.array([f['uv'] if f['uv'] is not None else [np.nan, np.nan] for f in features])
    np.testing.assert_array_equal(tr['uv'], uv)
    assert tr['visible'].sum() > 50


def test_render_window_truth_and_determinism(scene):
    full = scene.model('navcam_left', 0.0, -0.35)
    v = scene.render('navcam_left', 0.0, -0.35, window=(98, 69, 261, 255), spp=2, seed=7)
    assert v['image'].shape == (255, 261)
    assert v['model'].format() == full.subframe(98, 69, 261, 255).format()
    tr = v['truth']
    # Truth uv is the projection of each feature through the view's own model: the same
    # double-precision code, so to 1e-9 px; rows that do not project are NaN in both.
    q = v['model'].project(tr['xyz'])
    np.testing.assert_array_equal(np.isnan(q[:, 0]), ~tr['projects'])
    np.testing.assert_allclose(tr['uv'][tr['projects']], q[tr['projects']], rtol=0, atol=1e-9)
    board = np.char.startswith(tr['id'], 'inner_centre/dot/')
    assert tr['visible'][board].sum() == 100
    # Seeded: the same arguments give the same bytes; another seed other noise.
    again = scene.render('navcam_left', 0.0, -0.35, window=(98, 69, 261, 255), spp=2, seed=7)
    np.testing.assert_array_equal(again['image'], v['image'])
    other = scene.render('navcam_left', 0.0, -0.35, window=(98, 69, 261, 255), spp=2, seed=8)
    assert np.any(other['image'] != v['image'])
    with pytest.raises(ValueError, match='does not fit'):
        scene.render('navcam_left', window=(900, 0, 320, 240))
    # Every feature of the scene, without a camera.
    f = scene.features()
    assert len(f) == len(tr) and not f['visible'].any() and np.isnan(f['uv']).all()
    np.testing.assert_array_equal(f['xyz'], tr['xyz'])


def longest_stall(call):
    """Runs `call` in another thread while this one goes round a Python loop; returns (the longest
    time between two of the loop's rounds while `call` ran, how long `call` took). A call that
    holds the GIL stalls the loop for nearly all of its duration; one that releases it, for no more
    than the interpreter's switch interval (5 ms) and the machine's scheduling."""
    import time
    state = {'done': False, 'seconds': 0.0}

    def worker():
        t0 = time.perf_counter()
        call()
        state['seconds'] = time.perf_counter() - t0
        state['done'] = True

    t = threading.Thread(target=worker)
    last = time.perf_counter()
    stall = 0.0
    t.start()
    while not state['done']:
        now = time.perf_counter()
        stall = max(stall, now - last)
        last = now
    # A call that held the GIL ends the loop with one long stall: up to the round after it.
    stall = max(stall, time.perf_counter() - last)
    t.join()
    return stall, state['seconds']


# The GIL released during a render (about 0.5 s) and a projection of 3e6 CAHVORE points (about
# 0.25 s): the other thread's loop never stalls for half the call (held, it stalls for all of it;
# released, for a few ms, tens on a loaded machine).
MAX_STALL_FRACTION = 0.5


def test_gil_released(scene):
    # The check itself: libc's usleep called through ctypes.PyDLL keeps the GIL, and is caught.
    import ctypes
    stall, seconds = longest_stall(lambda: ctypes.PyDLL(None).usleep(300000))
    assert stall > MAX_STALL_FRACTION * seconds, 'the check missed a call that holds the GIL'
    stall, seconds = longest_stall(lambda: scene.render('navcam_left', 0.0, 0.0, spp=1))
    assert stall < MAX_STALL_FRACTION * seconds, 'render: stalled {:.3f} s of {:.3f} s'.format(stall, seconds)
    model = mastsim.read_model(os.path.join(os.path.dirname(__file__), '..', '..', 'data', 'flight-models',
                                            'm2020_navcam_left_sol670.cahvore'))
    p = model.c + model.a * 5 + np.random.default_rng(1).uniform(-1, 1, (3_000_000, 3))
    stall, seconds = longest_stall(lambda: model.project(p))
    assert stall < MAX_STALL_FRACTION * seconds, 'project: stalled {:.3f} s of {:.3f} s'.format(stall, seconds)


def test_render_detect_example():
    """examples/python/render_detect.py: OpenCV finds the board's 100 dots in the rendered view, and
    their residuals against truth have a mean below 0.1 px on each axis (a half-pixel error in either
    side's pixel convention would show as 0.5 px) and an RMS below 0.25 px (observed 0.05 px: blob
    centroids of 8-bit, noisy dots a few pixels across)."""
    import re
    import subprocess
    import sys
    from conftest import ROOT
    r = subprocess.run([sys.executable, os.path.join(ROOT, 'examples', 'python', 'render_detect.py')],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert 'OpenCV found 100 dots' in r.stdout, r.stdout
    rms = float(re.search(r'RMS ([0-9.]+) px', r.stdout).group(1))
    mx, my = map(float, re.search(r'mean residual \(x, y\): \(([-+0-9.]+), ([-+0-9.]+)\)', r.stdout).groups())
    assert rms < 0.25 and abs(mx) < 0.1 and abs(my) < 0.1, r.stdout


TARGETS = [[10.0, -2.0, 0.0], [6.0, 1.0, 0.1], [3.0, 2.5, 1.2], [0.0, 0.0, -5.0]]


@pytest.mark.parametrize('camera,aim', [('navcam_left', None), ('pancam_right', (400.0, 300.0))])
def test_point_matches_cli(mastsim_exe, scene, camera, aim):
    r = scene.point(camera, np.array(TARGETS), aim_pixel=aim, current=(0.1, -0.2))
    assert r['pan'].shape == (len(TARGETS),)
    for i, target in enumerate(TARGETS):
        args = ['point', 'solve', '--camera', camera, '--target'] + [repr(x) for x in target] + ['--from', '0.1', '-0.2']
        if aim:
            args += ['--aim'] + [repr(x) for x in aim]
        status, out, err = cli(mastsim_exe, args)
        if status != 0:
            # Unreachable: the CLI's one-line message carries the same reason.
            assert not r['ok'][i] and np.isnan(r['pan'][i])
            assert err == 'mastsim: --target: cannot be reached: ' + r['reason'][i] + '\n'
            continue
        ref = json.loads(out)
        assert r['ok'][i] and r['failure'][i] == 'none'
        # The same closed-form solve in double precision, printed in shortest round-trip digits.
        assert (r['pan'][i], r['tilt'][i], r['range_m'][i]) == (ref['pan_rad'], ref['tilt_rad'], ref['range_m'])
        # And it is a pointing: at those joints the target lands on the aim pixel of the camera's
        # true rover-frame model (the pointing solve's own bound, 1e-3 px; observed ~1e-12 px).
        at = scene.model(camera, r['pan'][i], r['tilt'][i], frame='rover')
        np.testing.assert_allclose(at.project(np.array(target)), r['aim_pixel'], rtol=0, atol=1e-3)
    assert r['ok'].sum() >= 2 and (~r['ok']).sum() >= 1
    with pytest.raises(mastsim.InputError, match="camera: camera 'hazcam_left' is on the body"):
        scene.point('hazcam_left', TARGETS[0])
