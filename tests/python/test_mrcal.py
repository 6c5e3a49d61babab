"""Model files through mrcal's Python reader (Debian's python3-mrcal 2.2): what mastsim.write_model
writes, mrcal reads as the same lens model and projects the same points to the same pixels.

The comparison reuses tests/camera/mrcal_crosscheck.py (the CLI's cross-check against mrcal): its
rigid step outside mrcal (p_cam = M^T (p - C) from the file's own numbers, since mrcal's extrinsics
cannot hold a skewed model), its point sampling, and its tolerances: TOL_PX for models mrcal made,
and its first-order skew bound for the slightly skewed flight CAHVOR models."""
import math
import os
import sys

import numpy as np
import pytest

import mastsim
from conftest import FLIGHT_MODELS, ROOT, flight_path

sys.path.insert(0, os.path.join(ROOT, 'tests', 'camera'))
import mrcal  # noqa: E402
import mrcal.cahvor  # noqa: E402
import mrcal_crosscheck as xc  # noqa: E402

SEED = 20261225
FLIGHT_CAHVOR = [f for f in FLIGHT_MODELS if f.endswith('.cahvor')]


def mrcal_through_file(path, p):
    """mrcal's reading of the file at `path` and its projection of points p (the file's frame):
    (lensmodel, imagersize, pixels)."""
    back = xc.read_with_mrcal(path)
    lm, intr = back.intrinsics()
    fields = xc.parse_jpl(path)
    M, C = xc.rigid_from_file(fields, intr)
    return lm, tuple(back.imagersize()), xc.mrcal_project(xc.to_cam(M, C, p), lm, intr), (fields, intr, M, C)


@pytest.mark.parametrize('name', FLIGHT_CAHVOR)
def test_flight_model_written_by_mastsim_read_by_mrcal(name, tmp_path):
    src = flight_path(name)
    model = mastsim.read_model(src)
    out = str(tmp_path / name)
    mastsim.write_model(model, out)
    fields = xc.parse_jpl(src)
    lm0, intr0, M0, _ = xc.flight_lens(fields)
    rng = np.random.default_rng(SEED)
    qpix = xc.pixel_samples(rng, model.width, model.height, xc.POINTS_PER_MODEL)
    p = xc.points_from_pixels(rng, qpix, lm0, intr0, M0, fields['C'])
    assert len(p) >= 0.9 * xc.POINTS_PER_MODEL
    lm, size, q_mrcal, (fB, intrB, MB, CB) = mrcal_through_file(out, p)
    assert xc.same_lensmodel(lm, lm0), 'mrcal read {} as {}'.format(lm0, lm)
    assert size == (model.width, model.height)
    q, mask = model.project(p, return_mask=True)
    assert mask.all()
    theta = xc.jpl_internal(fB['A'], fB['H'], fB['V'])[6]
    tol, _ = xc.flight_bound(fB, theta, lm, intrB, xc.to_cam(MB, CB, p))
    d = xc.compare(q, q_mrcal)
    worst = int(np.argmax(d / tol))
    assert d[worst] <= tol[worst], 'point {}: mastsim {} mrcal {} ({:.3g} px > {:.3g} px)'.format(
        p[worst], q[worst], q_mrcal[worst], d[worst], tol[worst])


KINDS = [('CAHV', None), ('CAHVOR', None), ('CAHVORE', 1), ('CAHVORE', 0), ('CAHVORE', 0.4)]


@pytest.mark.parametrize('kind,L', KINDS, ids=['CAHV', 'CAHVOR', 'CAHVORE_L1', 'CAHVORE_L0', 'CAHVORE_L0.4'])
def test_mrcal_model_round_trip(kind, L, tmp_path):
    """mrcal writes a model, mastsim reads and writes it (CAHVORE: mrcal22=True), mrcal reads that:
    the same lens model, and mrcal's projection through mastsim's file equals mastsim's projection
    of mrcal's file to mrcal_crosscheck's TOL_PX (mrcal's writer prints 10 decimals, so the
    comparison uses its file as read back, never its in-memory model)."""
    rng = np.random.default_rng(SEED)
    ext = '.cahvore' if kind == 'CAHVORE' else '.cahvor'
    for i in range(3):
        made = xc.random_model(rng, kind, L)
        src = str(tmp_path / 'mrcal_{}{}'.format(i, ext))
        mrcal.cahvor.write(src, made, 'test_mrcal')
        model = mastsim.read_model(src)
        assert model.kind == kind
        out = str(tmp_path / 'mastsim_{}{}'.format(i, ext))
        mastsim.write_model(model, out, mrcal22=True)

        back = xc.read_with_mrcal(src)
        lm_src, intr_src = back.intrinsics()
        M, C = xc.rigid_from_file(xc.parse_jpl(src), intr_src)
        W, H = back.imagersize()
        qpix = xc.pixel_samples(rng, int(W), int(H), xc.POINTS_PER_MODEL)
        p = xc.points_from_pixels(rng, qpix, lm_src, intr_src, M, C)
        if kind == 'CAHVORE':
            p = p[xc.cahvore_points_ok(xc.to_cam(M, C, p), intr_src, L)]
        assert len(p) >= 0.9 * xc.POINTS_PER_MODEL

        lm, size, q_mrcal, _ = mrcal_through_file(out, p)
        assert xc.same_lensmodel(lm, lm_src), 'mrcal read mastsim\'s file as {}, not {}'.format(lm, lm_src)
        assert size == (int(W), int(H))
        q = model.project(p)
        d = xc.compare(q, q_mrcal)
        assert d.max() <= xc.TOL_PX, 'model {}: {:.3g} px'.format(i, d.max())
