"""mastsim's camera models from Python: the vectorised paths against the scalar C++ path (the CLI),
round trips, Jacobians, model files and errors."""
import os

import numpy as np
import pytest

import mastsim
from conftest import FLIGHT_MODELS, cli, flight_path, image_points

SEED = 20261224

# The module's loops and `mastsim cmod project` evaluate the same C++ templates in double
# precision, and the CLI prints 17 significant digits (exact for a double), so they should agree to
# the last bit. 1e-9 px leaves room only for a compiler's different instruction choice in the two
# instantiations (a few ulp of a 1e4 px coordinate is ~1e-12 px); any real difference in the maths
# or in which rows have an image is far larger.
TOL_CLI_PX = 1e-9


def mixed_points(model, rng):
    """Points that see the image (and 20 px beyond its edges), random points all around the camera
    (many behind it: no image), and the camera centre itself."""
    _, p_img, ok = image_points(model, rng, 1500, margin=20.0)
    around = model.c + rng.uniform(-5, 5, (500, 3))
    return np.vstack((p_img[ok], around, model.c[None, :]))


@pytest.mark.parametrize('name', FLIGHT_MODELS)
def test_project_matches_cli(mastsim_exe, name, tmp_path):
    path = flight_path(name)
    model = mastsim.read_model(path)
    p = mixed_points(model, np.random.default_rng(SEED))
    status, out, err = cli(mastsim_exe, ['cmod', 'project', path],
                           ''.join('%.17g %.17g %.17g\n' % tuple(x) for x in p))
    assert status == 0, err
    q_cli = np.array([[float(t) for t in line.split()] for line in out.splitlines()])
    assert q_cli.shape == (len(p), 2)
    q, mask = model.project(p, return_mask=True)
    assert q.shape == (len(p), 2) and q.dtype == np.float64 and mask.dtype == np.bool_
    # The same rows have no image point, and those are NaN in both columns.
    np.testing.assert_array_equal(np.isnan(q_cli[:, 0]), ~mask)
    assert np.all(np.isnan(q[~mask]))
    assert mask.sum() > 0.5 * len(p) and (~mask).sum() > 0, 'the points should mix both cases'
    np.testing.assert_allclose(q[mask], q_cli[mask], rtol=0, atol=TOL_CLI_PX)


@pytest.mark.parametrize('name', FLIGHT_MODELS[:4])
def test_unproject_matches_cli(mastsim_exe, name):
    path = flight_path(name)
    model = mastsim.read_model(path)
    rng = np.random.default_rng(SEED)
    q = np.column_stack((rng.uniform(-100, model.width + 100, 500),
                         rng.uniform(-100, model.height + 100, 500)))
    status, out, err = cli(mastsim_exe, ['cmod', 'unproject', path],
                           ''.join('%.17g %.17g\n' % tuple(x) for x in q))
    assert status == 0, err
    ref = np.array([[float(t) for t in line.split()] for line in out.splitlines()])
    o, d, mask = model.unproject(q, return_mask=True)
    np.testing.assert_array_equal(np.isnan(ref[:, 0]), ~mask)
    np.testing.assert_allclose(np.hstack((o, d))[mask], ref[mask], rtol=0, atol=TOL_CLI_PX)


def test_project_shapes_and_nan_rows():
    model = mastsim.read_model(flight_path('k10_black_left.cahvor'))
    p = np.array([[0.1, 0.2, 5.0], [np.nan, 0, 5], [0, 0, 0]]) + model.c + 5 * model.a
    uv, jac, mask = model.project(p, jacobian=True, return_mask=True)
    assert uv.shape == (3, 2) and jac.shape == (3, 2, 3) and mask.shape == (3,)
    np.testing.assert_array_equal(mask, [True, False, True])
    assert np.all(np.isnan(uv[1])) and np.all(np.isnan(jac[1]))
    # One point (3,) -> (2,); a stack (K, N, 3) -> (K, N, 2); ints are converted to float64.
    assert model.project(p[0]).shape == (2,)
    np.testing.assert_array_equal(model.project(np.stack((p, p))), np.stack((uv, uv)))
    assert model.project(np.zeros((0, 3))).shape == (0, 2)
    assert model.project(np.array([[0, 0, 10]])).dtype == np.float64
    with pytest.raises(ValueError, match=r'points: expected an array of shape \(N, 3\), got shape \(4, 2\)'):
        model.project(np.zeros((4, 2)))


# A pixel's ray, gone out to its point and projected back, must land on the pixel. JPL's forward
# and inverse formulas are exact inverses only for a unit O (lambda = d - omega O is then normal to
# O; tests/camera/models_test.cpp FlightModelsRoundTrip), so the round trip is checked with O
# normalised. Newton (CAHVOR u, CAHVORE chi and theta) converges quadratically past its 1e-8 stop,
# so what remains is rounding: 1e-8 px as in that test, plus the rounding of the points themselves
# (4 ulp of |C| over the range, times |H|: the LCAM EDL model sits 3.4e6 m from its frame's
# origin). As written (|O| != 1) the gap reaches 5e-3 px at the M2020 fish-eye's corners: 1e-2 px.
TOL_ROUND_TRIP_PX = 1e-8
TOL_ROUND_TRIP_AS_WRITTEN_PX = 1e-2


def with_unit_o(model):
    if model.o is None:
        return model
    return mastsim.CameraModel(model.c, model.a, model.h, model.v, model.o / np.linalg.norm(model.o),
                               model.r, model.e, cahvore_type=model.cahvore_type or 1,
                               parameter=model.linearity or 0.0, width=model.width,
                               height=model.height)


@pytest.mark.parametrize('name', FLIGHT_MODELS)
@pytest.mark.parametrize('unit_o', [True, False], ids=['unit_O', 'as_written'])
def test_unproject_project_round_trip(name, unit_o):
    model = mastsim.read_model(flight_path(name))
    if unit_o:
        model = with_unit_o(model)
    rng = np.random.default_rng(SEED)
    q, p, ok = image_points(model, rng, 5000)
    # Every pixel of the image has a ray (a fish-eye's corners may lie outside its valid region).
    assert ok.mean() > 0.95, '{} of 5000 pixels without a ray'.format((~ok).sum())
    q2, ok2 = model.project(p[ok], return_mask=True)
    assert ok2.all()
    err = np.hypot(*(q2 - q[ok]).T)
    rng_m = np.linalg.norm(p[ok] - model.c, axis=1)
    rounding = 4 * 2.2e-16 * np.linalg.norm(model.c) / rng_m * np.linalg.norm(model.h)
    tol = (TOL_ROUND_TRIP_PX if unit_o else TOL_ROUND_TRIP_AS_WRITTEN_PX) + rounding
    worst = np.argmax(err / tol)
    assert err[worst] <= tol[worst], 'pixel {} -> {} ({:.3g} px, tolerance {:.3g})'.format(
        q[ok][worst], q2[worst], err[worst], tol[worst])


# d(uv)/d(point) against central differences with step h = 1e-5 x range, in a frame at the camera
# centre (the model moved by -C, which leaves d(uv)/d(point) unchanged) so that the differences are
# not rounded at the LCAM EDL model's 3.4e6 m from its origin. The truncation error is about
# (h/range)^2 = 1e-10 of |J| and the rounding ~ 1e-16 |uv| / h < 1e-9 of it; observed <= 2e-9
# with a unit O. 1e-6 of the row's largest entry catches a wrong term (a dropped distortion
# derivative is > 1e-3 relative at the image corners).
FD_STEP_REL = 1e-5
TOL_JAC_REL = 1e-6
# The analytic Jacobians of camera/cahvor.hpp and cahvore.hpp take lambda = d - omega O to be
# normal to O, which holds for a unit O only; as written, real files have |O| - 1 up to 4e-4
# (insight_idc_sol40) and the Jacobian is then off by up to about ||O| - 1| relative (observed
# 0.9 ||O| - 1| on the M2020 Navcams, 7e-6). Those files are checked against that bound.
TOL_JAC_PER_O_DEFECT = 2.0


def jacobian_error(model, p):
    """Largest |J - J_fd| relative to its row's largest entry, over points p (model frame)."""
    at_c = model.move([1, 0, 0, 0], -model.c)
    p = p - model.c
    uv, jac, mask = at_c.project(p, jacobian=True, return_mask=True)
    assert mask.all()
    h = FD_STEP_REL * np.linalg.norm(p, axis=1)
    fd = np.empty_like(jac)
    for k in range(3):
        step = np.zeros_like(p)
        step[:, k] = h
        fd[:, :, k] = (at_c.project(p + step) - at_c.project(p - step)) / (2 * h[:, None])
    scale = np.max(np.abs(jac), axis=2, keepdims=True)
    return float(np.max(np.abs(jac - fd) / scale))


@pytest.mark.parametrize('name', FLIGHT_MODELS)
def test_jacobian_vs_central_differences(name):
    as_written = mastsim.read_model(flight_path(name))
    model = with_unit_o(as_written)
    _, p, ok = image_points(model, np.random.default_rng(SEED), 300)
    err = jacobian_error(model, p[ok])
    assert err < TOL_JAC_REL, 'unit O: worst relative error {:.3g}'.format(err)
    if as_written.o is not None:
        defect = abs(np.linalg.norm(as_written.o) - 1)
        err = jacobian_error(as_written, p[ok])
        tol = TOL_JAC_REL + TOL_JAC_PER_O_DEFECT * defect
        assert err < tol, 'as written (|O| - 1 = {:.2g}): worst relative error {:.3g}'.format(
            defect, err)


@pytest.mark.parametrize('name', FLIGHT_MODELS)
def test_write_read_round_trip(name, tmp_path):
    model = mastsim.read_model(flight_path(name))
    out = str(tmp_path / ('copy' + model.extension))
    mastsim.write_model(model, out, comment='round trip')
    back = mastsim.read_model(out)
    assert (back.kind, back.width, back.height, back.cahvore_type, back.linearity) == \
        (model.kind, model.width, model.height, model.cahvore_type, model.linearity)
    # Shortest round-trip decimals: every number reads back to the same double.
    for field in 'cahvore':
        a, b = getattr(model, field), getattr(back, field)
        assert (a is None and b is None) or np.array_equal(a, b), field
    if model.covariance is not None:
        np.testing.assert_array_equal(back.covariance, model.covariance)
    assert back.format() == model.format()
    _, p, ok = image_points(model, np.random.default_rng(SEED), 200)
    np.testing.assert_array_equal(back.project(p[ok]), model.project(p[ok]))


def test_pickle_and_constructor():
    import pickle
    model = mastsim.read_model(flight_path('k10_black_left.cahvor'))
    back = pickle.loads(pickle.dumps(model))
    assert back.format() == model.format()
    built = mastsim.CameraModel(model.c, model.a, model.h, model.v, model.o, model.r,
                                width=model.width, height=model.height)
    p = model.c + 3 * model.a + np.array([[0.1, -0.2, 0.0], [0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(built.project(p), model.project(p))
    with pytest.raises(mastsim.InputError):
        mastsim.CameraModel(model.c, model.a, model.h, model.v, model.o)  # CAHVOR without r


def test_move_matches_cli(mastsim_exe, tmp_path):
    path = flight_path('msl_navcam_right_b_sol3423.cahvor')
    model = mastsim.read_model(path)
    quat = np.array([0.9, 0.1, -0.3, 0.2])  # not normalised: both normalise it
    t = np.array([0.3, -1.2, 0.05])
    out = str(tmp_path / 'moved.cahvor')
    status, _, err = cli(mastsim_exe, ['cmod', 'move', path, '--rotation'] + ['%.17g' % x for x in quat]
                         + ['--translation'] + ['%.17g' % x for x in t] + ['--out', out])
    assert status == 0, err
    moved = model.move(quat, t)
    ref = mastsim.read_model(out)
    for field in 'cahvor':
        np.testing.assert_array_equal(getattr(moved, field), getattr(ref, field))
    # A point moved with the model keeps its pixel, and the 3x3 matrix form is the same move.
    w, x, y, z = quat / np.linalg.norm(quat)
    R = np.array([[w*w + x*x - y*y - z*z, 2*(x*y - w*z), 2*(x*z + w*y)],
                  [2*(x*y + w*z), w*w - x*x + y*y - z*z, 2*(y*z - w*x)],
                  [2*(x*z - w*y), 2*(y*z + w*x), w*w - x*x - y*y + z*z]])
    _, p, ok = image_points(model, np.random.default_rng(SEED), 100)
    p = p[ok]
    # Rotating C, A, H, V, O and the points by the same R changes each pixel by rounding only
    # (a few ulp of the dot products): 1e-9 px.
    np.testing.assert_allclose(moved.project(p @ R.T + t), model.project(p), rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.move(R, t).c, moved.c, rtol=0, atol=1e-15)
    with pytest.raises(mastsim.InputError, match='rotation: w x y z: not a finite non-zero quaternion'):
        model.move([0, 0, 0, 0], t)


def test_linearize_and_rectify_match_cli(mastsim_exe, tmp_path):
    left, right = flight_path('k10_black_left.cahvor'), flight_path('k10_black_right.cahvor')
    lin_out = str(tmp_path / 'lin.cahv')
    status, _, err = cli(mastsim_exe, ['cmod', 'linearize', left, '--out', lin_out])
    assert status == 0, err
    lin = mastsim.read_model(left).linearize()
    assert lin.kind == 'CAHV'
    # The CLI's file and the module's model have the same numbers (the file's are exact).
    assert mastsim.read_model(lin_out).format() == lin.format()
    lo, ro = str(tmp_path / 'l.cahv'), str(tmp_path / 'r.cahv')
    status, _, err = cli(mastsim_exe, ['cmod', 'rectify', left, right, '--out-left', lo,
                                       '--out-right', ro, '--max-fov'])
    assert status == 0, err
    rl, rr = mastsim.rectify(mastsim.read_model(left), mastsim.read_model(right), max_fov=True)
    assert mastsim.read_model(lo).format() == rl.format()
    assert mastsim.read_model(ro).format() == rr.format()
    np.testing.assert_array_equal(rl.a, rr.a)
    # Rectified: a point's two images lie on one row (to rounding of a few ulp: 1e-9 px).
    p = rl.c + 5 * rl.a + np.array([[0.3, 0.4, 0.1], [-1.0, 0.2, 0.5], [0.6, -0.5, -0.3]])
    np.testing.assert_allclose(rl.project(p)[:, 1], rr.project(p)[:, 1], rtol=0, atol=1e-9)
    with pytest.raises(ValueError):
        mastsim.rectify(rl, rl)  # coincident centres


GOOD_CAHVOR_HEAD = ('Model = CAHVOR = perspective, distortion\nDimensions = 1024 768\nC = 1 2 3\n'
                    'A = 1 0 0\nH = 0 1 0\nV = 0 0 1\nO = 1 0 0\n')
BAD_MODELS = [
    # (file text, line and field the message must name)
    (GOOD_CAHVOR_HEAD + 'R = 0 0 1e999\n', 8, 'R'),
    ('Model = CAHV = perspective, linear\nC = 0 0 0\nA = 1 0 0\nH = 0 1 0\nV = x 0 1\n', 5, 'V'),
    (GOOD_CAHVOR_HEAD, 7, 'R'),  # O without R
    ('Model = CAHV = perspective, linear\nC = 0 0 0\nA = 1 0 0\n', 0, 'H'),  # truncated: no line
]


@pytest.mark.parametrize('text,line,field', BAD_MODELS, ids=['R_out_of_range', 'V_not_a_number', 'R_missing', 'truncated'])
def test_malformed_model_raises_cli_message(mastsim_exe, tmp_path, text, line, field):
    path = str(tmp_path / 'bad.cahvor')
    with open(path, 'w') as f:
        f.write(text)
    status, out, err = cli(mastsim_exe, ['cmod', 'info', path])
    assert status == 2 and out == ''
    assert err.startswith('mastsim: ') and err.count('\n') == 1
    cli_message = err[len('mastsim: '):].rstrip('\n')
    where = '{}{}: {}: '.format(path, ':{}'.format(line) if line else '', field)
    assert cli_message.startswith(where), cli_message
    with pytest.raises(mastsim.InputError) as info:
        mastsim.read_model(path)
    assert isinstance(info.value, ValueError)
    assert str(info.value) == cli_message
    assert (info.value.source, info.value.line, info.value.field) == (path, line, field)
    # The same text parsed from a string names the source it is given.
    with pytest.raises(mastsim.InputError) as info:
        mastsim.parse_model(text, 'notebook cell')
    assert str(info.value) == cli_message.replace(path, 'notebook cell', 1)


def test_missing_file_raises_cli_message(mastsim_exe, tmp_path):
    path = str(tmp_path / 'none.cahvor')
    status, _, err = cli(mastsim_exe, ['cmod', 'info', path])
    assert status == 2
    with pytest.raises(mastsim.InputError) as info:
        mastsim.read_model(path)
    assert 'mastsim: ' + str(info.value) + '\n' == err


def test_example_runs():
    """examples/python/project_points.py, the tour docs/python.md points to, runs to the end."""
    import subprocess
    import sys
    from conftest import ROOT
    r = subprocess.run([sys.executable, os.path.join(ROOT, 'examples', 'python', 'project_points.py')],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'InputError: my cell:5: V:' in r.stdout
