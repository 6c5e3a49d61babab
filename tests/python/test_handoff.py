"""The geometric handoff from Python: triangulation over arrays from the current stereo pair, then
projection into the next pair (docs/handoff.md), with the rig's true rover-frame models."""
import numpy as np
import pytest

import mastsim

SEED = 20261226


@pytest.fixture(scope='module')
def pairs():
    scene = mastsim.Scene()
    cur = [scene.model(c, 0.1, -0.3, frame='rover') for c in ('navcam_left', 'navcam_right')]
    nxt = [scene.model(c, 0.12, -0.28, frame='rover') for c in ('pancam_left', 'pancam_right')]
    return cur, nxt


def targets(cam, rng, n):
    """Points 3-20 m out that the camera sees within its central half (rover frame)."""
    q = np.column_stack((rng.uniform(0.25, 0.75, n) * cam.width, rng.uniform(0.25, 0.75, n) * cam.height))
    o, d = cam.unproject(q)
    return o + d * rng.uniform(3, 20, n)[:, None]


# From exact image points the rays meet at the target, so both methods return it up to rounding and
# the Gauss-Newton stop: observed 1e-10 m (midpoint) and 5e-13 m (optimal) at 3-20 m. 1e-8 m
# (5e-4 px at the Pancam's 20 m) fails on any wrong step or frame. The next pair's predictions
# follow to 1e-6 px.
TOL_POINT_M = 1e-8
TOL_PREDICTION_PX = 1e-6


@pytest.mark.parametrize('method', ['midpoint', 'optimal'])
def test_triangulate_exact_points_and_predict(pairs, method):
    (cl, cr), (nl, nr) = pairs
    rng = np.random.default_rng(SEED)
    p = targets(cl, rng, 300)
    ql, ok_l = cl.project(p, return_mask=True)
    qr, ok_r = cr.project(p, return_mask=True)
    keep = ok_l & ok_r
    assert keep.mean() > 0.8
    r = mastsim.triangulate(cl, cr, ql[keep], qr[keep], method=method)
    assert r['ok'].all(), r['reason'][int(np.argmin(r['ok']))]
    np.testing.assert_allclose(r['points'], p[keep], rtol=0, atol=TOL_POINT_M)
    assert np.all(r['gap_m'] < TOL_POINT_M)
    for nxt in (nl, nr):
        a, ma = nxt.project(r['points'], return_mask=True)
        b, mb = nxt.project(p[keep], return_mask=True)
        np.testing.assert_array_equal(ma, mb)
        np.testing.assert_allclose(a[ma], b[mb], rtol=0, atol=TOL_PREDICTION_PX)
    if method == 'midpoint':
        assert np.isnan(r['covariance']).all() and np.isnan(r['rms_px']).all()


def test_optimal_covariance_matches_the_scatter(pairs):
    """sigma^2 (J^T J)^-1 against the scatter of 4000 triangulations of one target from image points
    with Gaussian noise sigma: the mean squared Mahalanobis distance of a 3-D Gaussian is 3, with a
    standard error of sqrt(6 / 4000) = 0.039 here; 3 +- 0.25 (over 6 standard errors) leaves room
    for the small nonlinearity at 10 m and fails for a covariance off by 10 % in scale."""
    (cl, cr), _ = pairs
    rng = np.random.default_rng(SEED)
    o, d = cl.unproject(np.array([cl.width * 0.55, cl.height * 0.45]))
    p = o + 10 * d
    sigma = 0.5
    n = 4000
    ql = cl.project(p) + rng.normal(0, sigma, (n, 2))
    qr = cr.project(p) + rng.normal(0, sigma, (n, 2))
    r = mastsim.triangulate(cl, cr, ql, qr, sigma_px=sigma)
    assert r['ok'].all()
    exact = mastsim.triangulate(cl, cr, cl.project(p)[None], cr.project(p)[None], sigma_px=sigma)
    cov = exact['covariance'][0]
    np.testing.assert_allclose(cov, cov.T, rtol=1e-9, atol=0)
    # The covariance scales with sigma^2 (the same Jacobians).
    double = mastsim.triangulate(cl, cr, cl.project(p)[None], cr.project(p)[None], sigma_px=2 * sigma)
    np.testing.assert_allclose(double['covariance'][0], 4 * cov, rtol=1e-9, atol=0)
    e = r['points'] - p
    m2 = np.einsum('ni,ij,nj->n', e, np.linalg.inv(cov), e)
    assert abs(m2.mean() - 3) < 0.25, 'mean squared Mahalanobis distance {:.3f}'.format(m2.mean())


def test_triangulate_failures(pairs):
    (cl, cr), _ = pairs
    r = mastsim.triangulate(cl, cr, np.array([[np.nan, 1.0], [500, 400]]), np.array([[1.0, 1.0], [500, 400]]))
    assert not r['ok'][0] and r['reason'][0] == 'an image point is not finite' and np.isnan(r['points'][0]).all()
    with pytest.raises(mastsim.InputError, match="method: 'best' is not midpoint or optimal"):
        mastsim.triangulate(cl, cr, np.zeros((1, 2)), np.zeros((1, 2)), method='best')
    with pytest.raises(ValueError, match='same shape'):
        mastsim.triangulate(cl, cr, np.zeros((2, 2)), np.zeros((1, 2)))
