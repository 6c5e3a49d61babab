#!/usr/bin/python3
r"""Independent cross-check of `mastsim cmod project` against mrcal 2.2 (Debian python3-mrcal).

Run (mrcal is importable only with the system interpreter):

    /usr/bin/python3 tests/camera/mrcal_crosscheck.py --mastsim /path/to/mastsim

What is checked (see docs/ref/cahvor.md, sections 3, 4, 7.3 and 8):

* Direction A (mrcal writes, mastsim reads). Seeded random but realistic models -- CAHV
  (LENSMODEL_PINHOLE), CAHVOR (LENSMODEL_CAHVOR) and CAHVORE with E = 0 for linearity 1, 0 and
  random L in (0.1, 0.9) (LENSMODEL_CAHVORE_linearity=L) -- are written with mrcal's .cahvor
  writer and re-read with mrcal's reader, so both sides use the numbers as written (mrcal prints
  10 decimals). mastsim projects points given in the model's frame; on the mrcal side the rigid
  step is done here, p_cam = M^T (p - C) with M = [H' V' A] and C taken from the written file, and
  mrcal is used only for the lens model, q = mrcal.project(p_cam, lensmodel, intrinsics).
  The rigid step does not use the cameramodel's Rodrigues extrinsics: mrcal 2.2's r_from_R is
  wrong within ~1e-5 rad of a 180 deg rotation and loses digits well before (up to ~2e-5 px
  here), which is printed as info. The same CAHVORE L = 1 and L = 0 files are also given to
  mastsim with the Model line rewritten as JPL's `CAHVORE1 = perspective, distortion, pupil` and
  `CAHVORE2 = fish-eye` (types 1 and 2, which mrcal 2.2 cannot read). The same models are also
  written at full precision in mrcal's layout (group "A full-precision file") and compared with
  mrcal's in-memory model at a tolerance of 1e-9 px (see TOL_EXACT_PX).
* Direction B (mastsim writes, mrcal reads). Each of those files goes through
  `mastsim cmod move FILE --rotation 1 0 0 0 --translation 0 0 0 --out OUT` (CAHVORE:
  `--mrcal22`, so types 1/2 come out as `CAHVORE3,<L> = general`); mrcal must read OUT as the same
  lens model, and mrcal's projection of the same points through OUT (rigid step from OUT's numbers,
  lens model from mrcal's reader) must agree with mastsim's projection of the original file.
* Real flight models in data/flight-models/*.cahvor (CAHV and CAHVOR). They are slightly
  skewed (Theta != -90 deg) and |A|, |O| != 1, which mrcal's own extrinsics cannot represent, so
  the rigid step is done here as cahvor.md section 8 says (p_cam = M^T (p - C), M = [H' V' A] from
  the internal-parameter formulas of section 2.3) and mrcal gets only the lens model (fx = hs,
  fy = vs, cx = hc, cy = vc, alpha/beta of O in those camera axes as in section 7.3). CAHV files
  must then agree exactly; for CAHVOR the distortion is evaluated by mrcal in the slightly skewed
  frame, so a bound proportional to the skew is used (see flight_bound()). The CAHVORE flight files
  (*.cahvore) all have E != 0 and are skipped: mrcal 2.2 replaces p by p/|p| before solving for
  theta (cahvor.md section 8), so it is not exact for non-central models.

Output: one line per group (kind, models, points, max |dq| px), then `N passed, M failed`.
Exit status 0 only if no group failed.
"""

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import mrcal
import mrcal.cahvor

SEED = 20240611

# Both sides are double-precision evaluations of the same formulas on identical numbers: mrcal's
# writer prints only 10 decimals, so every comparison with a mrcal-written file uses that file as
# re-read by mrcal, never the in-memory model; mastsim writes shortest round-trip decimals, so its
# files are exact. Observed: ~1e-12 px with full-precision files, up to ~5e-8 px with mrcal's
# 10-decimal files (see TOL_EXACT_PX). 1e-6 px leaves ample margin yet catches any formula-level
# discrepancy (1e-6 px at f = 4000 px is a 2.5e-10 rad ray error).
TOL_PX = 1e-6
# With 10 decimals the [H' V' A] frame computed from the file is orthonormal only to ~1e-10 and
# |O| - 1 ~ 1e-10, so mrcal evaluates the distortion in a frame skewed by ~1e-10 and the two
# sides differ by up to a few 1e-8 px at wide-angle corners (1e-12 px for CAHV). The same models
# written at full precision (group "A full-precision file") agree to ~1e-12 px and are checked
# against this tighter tolerance, which 1e-6 alone would not catch (e.g. a loose Newton stop).
TOL_EXACT_PX = 1e-9

# Safety factor of the first-order skew bound used for the skewed flight CAHVOR models.
SKEW_BOUND_FACTOR = 3.0

MODELS_PER_KIND = 20
POINTS_PER_MODEL = 200
RANGE_M = (0.5, 50.0)

# Sizes (width, height) of real rover / lab cameras.
IMAGE_SIZES = [(640, 480), (752, 480), (1024, 768), (1024, 1024), (1280, 960), (1296, 966),
               (1328, 1184), (1600, 1200), (1648, 1200), (2048, 1536)]

# CAHVORE points stay at theta <= THETA_MAX from O (wide fisheye, but realistic), and
# theta*|L| <= pi/2 - THETA_L_MARGIN, well inside the bound of both mastsim (>= pi/2 - 1e-15) and
# mrcal 2.2 (> pi/2), where mrcal.project would raise.
THETA_MAX = 1.40
THETA_L_MARGIN = 0.15

FLIGHT_DIR = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                           '..', '..', 'data', 'flight-models'))


class CheckError(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# Small helpers

class quiet_stderr:
    """Silence file descriptor 2 (mrcal's C code prints 'theta out of bounds' there)."""

    def __enter__(self):
        sys.stderr.flush()
        self.saved = os.dup(2)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)

    def __exit__(self, *exc):
        sys.stderr.flush()
        os.dup2(self.saved, 2)
        os.close(self.saved)


def parse_jpl(path):
    """Minimal reader of the key = value lines of a JPL model file (matrix rows are skipped)."""
    fields = {}
    with open(path) as f:
        for line in f:
            s = line.strip()
            if not s or s.startswith('#') or '=' not in s:
                continue
            key, _, value = s.partition('=')
            fields[' '.join(key.split())] = value.strip()
    out = {'Model': fields.get('Model', '')}
    for k in ('C', 'A', 'H', 'V', 'O', 'R', 'E'):
        if k in fields:
            out[k] = np.array([float(x) for x in fields[k].split()])
    if 'Dimensions' in fields:
        out['Dimensions'] = [int(x) for x in fields['Dimensions'].split()]
    return out


def rigid_from_file(fields, intrinsics):
    """(M, C) with M = [H' V' A] (columns) from the file's numbers, H' = (H - cx A)/fx and
    V' = (V - cy A)/fy with the (fx, fy, cx, cy) that mrcal's reader derived from the same numbers.
    Then fx H' + cx A = H and fy V' + cy A = V hold for any A, so the pinhole step of
    mrcal.project(M^T (p - C)) is JPL's (d.H)/(d.A), (d.V)/(d.A) exactly."""
    fx, fy, cx, cy = intrinsics[:4]
    A, H, V = fields['A'], fields['H'], fields['V']
    M = np.column_stack(((H - cx * A) / fx, (V - cy * A) / fy, A))
    return M, fields['C']


def jpl_internal(A, H, V):
    """cmod_cahv_internal (cahvor.md section 2.3): hs, hc, vs, vc, H', V', theta."""
    hc = A @ H
    hs = np.linalg.norm(np.cross(A, H))
    vc = A @ V
    vs = np.linalg.norm(np.cross(A, V))
    Hp = (H - hc * A) / hs
    Vp = (V - vc * A) / vs
    theta = math.atan2(np.cross(V, H) @ A, np.cross(A, V) @ np.cross(A, H))
    return hs, hc, vs, vc, Hp, Vp, theta


def to_cam(M, C, p):
    """p_cam = M^T (p - C) for an array of points (N, 3)."""
    return (p - C) @ M


def from_cam(M, C, pcam):
    """Inverse of to_cam (M need not be orthogonal): p = C + M^-T p_cam."""
    return C + np.linalg.solve(M.T, pcam.T).T


def linearity(lensmodel):
    return mrcal.lensmodel_metadata_and_config(lensmodel).get('linearity')


def same_lensmodel(a, b):
    if a.startswith('LENSMODEL_CAHVORE') and b.startswith('LENSMODEL_CAHVORE'):
        return linearity(a) == linearity(b)
    return a == b


def mrcal_project(pcam, lensmodel, intrinsics):
    """mrcal.project; for CAHVORE, mrcal 2.2 raises for the whole call if one point is out of
    bounds, so fall back to point-by-point projection (NaN for the failing points)."""
    try:
        return mrcal.project(np.ascontiguousarray(pcam), lensmodel, intrinsics)
    except Exception:
        q = np.full((len(pcam), 2), np.nan)
        for i, p in enumerate(pcam):
            try:
                q[i] = mrcal.project(np.ascontiguousarray(p), lensmodel, intrinsics)
            except Exception:
                pass
        return q


class Mastsim:
    def __init__(self, exe):
        self.exe = exe
        self.calls = 0

    def run(self, args, stdin=''):
        self.calls += 1
        # 120 s a command, multiplied in instrumented builds (tests/CMakeLists.txt).
        limit = 120 * int(os.environ.get('MASTSIM_TEST_TIME_SCALE', '1'))
        r = subprocess.run([self.exe, 'cmod'] + args, input=stdin, capture_output=True,
                           text=True, timeout=limit)
        if r.returncode != 0:
            raise CheckError('mastsim cmod {} failed (exit {}): {}'.format(
                ' '.join(args), r.returncode, r.stderr.strip()[:500]))
        return r.stdout

    def project(self, path, p):
        text = ''.join('%.17g %.17g %.17g\n' % tuple(x) for x in p)
        lines = self.run(['project', path], text).split('\n')
        lines = [l for l in lines if l.strip()]
        if len(lines) != len(p):
            raise CheckError('mastsim cmod project {}: {} output lines for {} points'.format(
                path, len(lines), len(p)))
        q = np.array([[float(t) for t in l.split()] for l in lines])
        if q.shape != (len(p), 2):
            raise CheckError('mastsim cmod project {}: malformed output'.format(path))
        return q

    def move_identity(self, path, out, mrcal22):
        args = ['move', path, '--rotation', '1', '0', '0', '0', '--translation', '0', '0', '0',
                '--out', out]
        if mrcal22:
            args.append('--mrcal22')
        self.run(args)


def read_with_mrcal(path):
    # mrcal.cameramodel() uses the .cahvor reader directly only for names ending in .cahvor.
    if path.endswith('.cahvor'):
        return mrcal.cameramodel(path)
    return mrcal.cahvor.read(path)


def pixel_samples(rng, W, H, n):
    """Pixels across the whole image: the four extreme corners (+-0.5, the image spans
    [-0.5, W-0.5] x [-0.5, H-0.5]), the edge midpoints, the centre, then uniform."""
    x0, x1, y0, y1 = -0.5, W - 0.5, -0.5, H - 0.5
    xm, ym = (W - 1) / 2, (H - 1) / 2
    fixed = [(x0, y0), (x1, y0), (x0, y1), (x1, y1),
             (xm, y0), (xm, y1), (x0, ym), (x1, ym), (xm, ym)]
    q = np.array(fixed + [(0, 0)] * (n - len(fixed)), dtype=float)
    q[len(fixed):, 0] = rng.uniform(x0, x1, n - len(fixed))
    q[len(fixed):, 1] = rng.uniform(y0, y1, n - len(fixed))
    return q


def cahvore_rays(qpix, intrinsics, L):
    """Rays (camera frame) of pixels for CAHVORE with E = 0, by cmod_cahvore_2d_to_3d_general
    (cahvor.md section 4.3) in numpy. Only used to place test points near the wanted pixels:
    mrcal 2.2 unprojects CAHVORE with scipy, point by point, which is far too slow here. The
    points' exact pixels do not matter (both sides project the same points); points_from_pixels
    checks with mrcal.project that they land in the image."""
    fx, fy, cx, cy, a, b, r0, r1, r2 = intrinsics[:9]
    o = np.array((math.sin(a) * math.cos(b), math.sin(b), math.cos(a) * math.cos(b)))
    rp = np.column_stack(((qpix[:, 0] - cx) / fx, (qpix[:, 1] - cy) / fy, np.ones(len(qpix))))
    zp = rp @ o
    l3 = rp - zp[:, None] * o
    lam = np.linalg.norm(l3, axis=1)
    target = lam / zp
    chi = target.copy()
    for _ in range(50):
        chi = chi - ((1 + r0) * chi + r1 * chi ** 3 + r2 * chi ** 5 - target) / (
            (1 + r0) + 3 * r1 * chi ** 2 + 5 * r2 * chi ** 4)
    theta = np.arctan(L * chi) / L if L > 1e-15 else chi
    u = l3 / np.maximum(lam, 1e-300)[:, None]
    return np.sin(theta)[:, None] * u + np.cos(theta)[:, None] * o


def points_from_pixels(rng, qpix, lensmodel, intrinsics, M, C):
    """Go out along the rays of qpix (mrcal.unproject; CAHVORE: cahvore_rays()) to random ranges;
    return points in the model's frame. Rays that could not be unprojected or whose points do not
    project (mrcal) into the image within 1 px of where they should are dropped."""
    if lensmodel.startswith('LENSMODEL_CAHVORE'):
        v = cahvore_rays(qpix, intrinsics, linearity(lensmodel))
    else:
        v = mrcal.unproject(np.ascontiguousarray(qpix), lensmodel, intrinsics)
    ok = np.all(np.isfinite(v), axis=1)
    with quiet_stderr():
        q = mrcal_project(np.ascontiguousarray(v[ok]), lensmodel, intrinsics)
    ok[ok] = np.hypot(q[:, 0] - qpix[ok, 0], q[:, 1] - qpix[ok, 1]) < 1.0
    v = v[ok]
    v /= np.linalg.norm(v, axis=1)[:, None]
    r = np.exp(rng.uniform(math.log(RANGE_M[0]), math.log(RANGE_M[1]), len(v)))
    return from_cam(M, C, v * r[:, None])


def compare(q_ms, q_ref):
    """Max |dq| over points; a NaN on either side (all points are projectable) counts as inf."""
    d = np.hypot(q_ms[:, 0] - q_ref[:, 0], q_ms[:, 1] - q_ref[:, 1])
    d[~np.isfinite(d)] = np.inf
    return d


class Group:
    def __init__(self, name):
        self.name = name
        self.models = 0
        self.points = 0
        self.max_dq = 0.0
        self.errors = []
        self.worst = None
        self.info = ''
        self.details = []  # printed with --verbose

    def add(self, label, p, q_ms, q_ref, tol):
        """tol: a number, or one bound per point."""
        d = compare(q_ms, q_ref)
        tol = np.broadcast_to(np.asarray(tol, dtype=float), d.shape)
        self.models += 1
        self.points += len(d)
        i = int(np.argmax(d))
        if d[i] >= self.max_dq:
            self.max_dq = float(d[i])
            self.worst = (label, p[i], q_ms[i], q_ref[i])
        bad = d > tol
        if np.any(bad):
            j = int(np.argmax(np.where(bad, d / tol, -1)))
            self.errors.append('{}: {} of {} points off by more than the tolerance; worst point '
                               '{} -> mastsim {} mrcal {} (|dq| = {:.3g} px, tolerance {:.3g} px)'
                               .format(label, int(bad.sum()), len(d),
                                       np.array2string(p[j], precision=12),
                                       np.array2string(q_ms[j], precision=10),
                                       np.array2string(q_ref[j], precision=10), d[j], tol[j]))

    def fail(self, msg):
        self.errors.append(msg)

    @property
    def ok(self):
        return not self.errors and self.models > 0


# ---------------------------------------------------------------------------------------------
# Random models

def random_rotation(rng, near_pi=False):
    if near_pi:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        return axis * (math.pi - 1e-5)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[w*w + x*x - y*y - z*z, 2*(x*y - w*z), 2*(x*z + w*y)],
                  [2*(x*y + w*z), w*w - x*x + y*y - z*z, 2*(y*z - w*x)],
                  [2*(x*z - w*y), 2*(y*z + w*x), w*w - x*x - y*y + z*z]])
    return mrcal.r_from_R(R)


def chi_of_theta(theta, L):
    if L > 1e-15:
        return math.tan(L * theta) / L
    if L < -1e-15:
        return math.sin(L * theta) / L
    return theta


def random_model(rng, kind, L=None, near_pi=False):
    """kind: 'CAHV', 'CAHVOR' or 'CAHVORE' (E = 0, linearity L). Returns a mrcal.cameramodel."""
    W, H = IMAGE_SIZES[rng.integers(len(IMAGE_SIZES))]
    sgn = lambda: rng.choice((-1.0, 1.0))
    # Principal point 5-30 px off centre.
    cx = (W - 1) / 2 + sgn() * rng.uniform(5, 30)
    cy = (H - 1) / 2 + sgn() * rng.uniform(5, 30)
    rc = math.hypot(W / 2 + 30, H / 2 + 30)  # corner distance from the principal point, bound
    alpha = math.radians(sgn() * rng.uniform(0.5, 4.0))
    beta = math.radians(sgn() * rng.uniform(0.5, 4.0))
    tilt = math.hypot(alpha, beta)
    if kind == 'CAHVORE':
        theta_max = THETA_MAX - tilt
        if L > 0:
            theta_max = min(theta_max, (math.pi / 2 - THETA_L_MARGIN) / L - tilt)
        chi_max = chi_of_theta(theta_max, L)
    else:
        chi_max = math.tan(1.05)  # corner up to ~60 deg off axis
    fmin = max(400.0, 1.08 * rc / chi_max)  # 8 % margin for the distortion
    fx = math.exp(rng.uniform(math.log(fmin), math.log(4000.0)))
    fy = fx * (1 + rng.uniform(-2e-3, 2e-3))
    # Distortion: D px (3..50, either sign) at the image corner, |mu| <= 5 % there so that the
    # distortion stays monotonic (unprojection well defined).
    chi_c = rc / fx
    D = sgn() * min(rng.uniform(3, 50), 0.05 * fx * chi_c)
    mu_c = D / (fx * chi_c)
    tau_c = chi_c ** 2
    w = rng.uniform(0.3, 1.0)
    rho0 = rng.uniform(-2e-4, 2e-4)
    rho1 = w * mu_c / tau_c
    rho2 = sgn() * (1 - w) * mu_c / tau_c ** 2
    if kind == 'CAHV':
        lensmodel, intr = 'LENSMODEL_PINHOLE', [fx, fy, cx, cy]
    elif kind == 'CAHVOR':
        lensmodel, intr = 'LENSMODEL_CAHVOR', [fx, fy, cx, cy, alpha, beta, rho0, rho1, rho2]
    else:
        lensmodel = 'LENSMODEL_CAHVORE_linearity={}'.format(L)
        intr = [fx, fy, cx, cy, alpha, beta, rho0, rho1, rho2, 0.0, 0.0, 0.0]
    # Extrinsics: any rotation, camera centre a few metres from the reference origin.
    r = random_rotation(rng, near_pi)
    Cc = rng.uniform(-3, 3, 3)
    t = -mrcal.R_from_r(r) @ Cc
    return mrcal.cameramodel(intrinsics=(lensmodel, np.array(intr, dtype=float)),
                             imagersize=np.array((W, H), dtype=np.int32),
                             extrinsics_rt_fromref=np.concatenate((r, t)))


def cahvore_points_ok(pcam, intrinsics, L):
    """Keep points with theta <= THETA_MAX from o and theta*|L| <= pi/2 - THETA_L_MARGIN."""
    a, b = intrinsics[4], intrinsics[5]
    o = np.array((math.sin(a) * math.cos(b), math.sin(b), math.cos(a) * math.cos(b)))
    th = np.arccos(np.clip(pcam @ o / np.linalg.norm(pcam, axis=1), -1, 1))
    return (th <= THETA_MAX) & (th * abs(L) <= math.pi / 2 - THETA_L_MARGIN)


# ---------------------------------------------------------------------------------------------
# Random-model groups (directions A and B)

def write_full_precision(path, model):
    """The file mrcal.cahvor.write would write (same layout and formulas: H = fx H' + cx A,
    V = fy V' + cy A, O = R_toref (sin a cos b, sin b, cos a cos b)) but with 17 significant
    digits, from the in-memory model."""
    lensmodel, intr = model.intrinsics()
    Rt = model.extrinsics_Rt_toref()
    R, C = Rt[:3], Rt[3]
    fx, fy, cx, cy = intr[:4]
    A = R[:, 2]
    vecs = [('C', C), ('A', A), ('H', fx * R[:, 0] + cx * A), ('V', fy * R[:, 1] + cy * A)]
    if lensmodel == 'LENSMODEL_PINHOLE':
        line = 'CAHV = perspective, linear'
    else:
        a, b = intr[4:6]
        vecs += [('O', R @ np.array((math.sin(a) * math.cos(b), math.sin(b),
                                     math.cos(a) * math.cos(b)))), ('R', intr[6:9])]
        if lensmodel == 'LENSMODEL_CAHVOR':
            line = 'CAHVOR = perspective, distortion'
        else:
            line = 'CAHVORE3,{} = general'.format(lensmodel.split('=')[1])
            vecs.append(('E', intr[9:12]))
    W, H = model.imagersize()
    with open(path, 'w') as f:
        f.write('# mrcal_crosscheck: full-precision copy\nDimensions = {} {}\nModel = {}\n'.format(
            int(W), int(H), line))
        for k, v in vecs:
            f.write('{} = {!r} {!r} {!r}\n'.format(k, *map(float, v)))
    return R, C


def check_random(ms, tmp, rng, groups):
    kinds = [('CAHV', 'CAHV', None, None),
             ('CAHVOR', 'CAHVOR', None, None),
             ('CAHVORE L=1', 'CAHVORE', 1, 'CAHVORE1 = perspective, distortion, pupil'),
             ('CAHVORE L=0', 'CAHVORE', 0, 'CAHVORE2 = fish-eye'),
             ('CAHVORE L rand', 'CAHVORE', 'rand', None)]
    for label, kind, L0, jpl_type_line in kinds:
        short = label.replace(' ', '_').replace('=', '')
        gA = groups.setdefault('A ' + label, Group('A mrcal->mastsim ' + label))
        gF = groups.setdefault('A17 ' + label, Group('A full-precision file ' + label))
        gB = groups.setdefault('B ' + label, Group('B mastsim->mrcal ' + label))
        if jpl_type_line:
            tname = jpl_type_line.split()[0]
            gAt = groups.setdefault('A ' + tname, Group('A mrcal->mastsim ' + tname + ' file'))
            gBt = groups.setdefault('B ' + tname, Group('B mastsim->mrcal ' + tname + ' --mrcal22'))
        rt_info = [0.0, 0.0]  # rt path: max over ordinary models, model 0 (near 180 deg)
        for i in range(MODELS_PER_KIND):
            L = round(float(rng.uniform(0.1, 0.9)), 3) if L0 == 'rand' else L0
            tag = '{}[{}]{}'.format(short, i, '' if L is None else ' L={}'.format(L))
            # Model 0 of each kind is rotated by pi - 1e-5: rotations near 180 deg are legal.
            model = random_model(rng, kind, L, near_pi=(i == 0))
            ext = '.cahvore' if kind == 'CAHVORE' else '.cahvor'
            path = os.path.join(tmp, 'm_{}_{}{}'.format(short, i, ext))
            mrcal.cahvor.write(path, model, 'mrcal_crosscheck random model')
            try:
                # Re-read: the numbers as written (10 decimals) are what both sides use.
                back = read_with_mrcal(path)
                lm, intr = back.intrinsics()
                if not same_lensmodel(lm, model.intrinsics()[0]):
                    raise CheckError('mrcal re-read {} as {}'.format(
                        model.intrinsics()[0], lm))
                # Rigid step from the file's own numbers, not from back.extrinsics_*(): the
                # cameramodel stores a Rodrigues vector, and mrcal 2.2's r_from_R is wrong within
                # ~1e-5 rad of a 180 deg rotation (and loses precision well before that).
                M, C = rigid_from_file(parse_jpl(path), intr)
                W, H = back.imagersize()
                qpix = pixel_samples(rng, int(W), int(H), POINTS_PER_MODEL)
                p = points_from_pixels(rng, qpix, lm, intr, M, C)
                if kind == 'CAHVORE':
                    p = p[cahvore_points_ok(to_cam(M, C, p), intr, L)]
                if len(p) < 0.9 * POINTS_PER_MODEL:
                    raise CheckError('only {} usable points'.format(len(p)))
                q_ref = mrcal_project(to_cam(M, C, p), lm, intr)
                q_ms = ms.project(path, p)
                gA.add(tag, p, q_ms, q_ref, TOL_PX)
                # Informational: mrcal's own extrinsics (rt_fromref) for the rigid step.
                with quiet_stderr():
                    q_rt = mrcal_project(
                        mrcal.transform_point_rt(back.extrinsics_rt_fromref(), p), lm, intr)
                k = 1 if i == 0 else 0
                rt_info[k] = max(rt_info[k], float(np.max(compare(q_ms, q_rt))))
            except Exception as e:
                gA.fail('{}: {}'.format(tag, e))
                continue

            # The same model written at full precision: no 10-decimal rounding, so mrcal's
            # camera frame is orthonormal to ~1e-16 and the agreement must be much closer.
            try:
                fpath = path.replace(ext, '_full' + ext)
                R0, C0 = write_full_precision(fpath, model)
                lm0, intr0 = model.intrinsics()
                gF.add(tag, p, ms.project(fpath, p),
                       mrcal_project(to_cam(R0, C0, p), lm0, intr0), TOL_EXACT_PX)
            except Exception as e:
                gF.fail('{}: {}'.format(tag, e))

            # Direction B: mastsim writes (identity move), mrcal reads.
            try:
                out = os.path.join(tmp, 'moved_' + os.path.basename(path))
                ms.move_identity(path, out, kind == 'CAHVORE')
                mB = read_with_mrcal(out)
                lmB, intrB = mB.intrinsics()
                if not same_lensmodel(lmB, lm):
                    raise CheckError('mrcal read mastsim\'s file as {}, expected {}'.format(
                        lmB, lm))
                if tuple(mB.imagersize()) != tuple(back.imagersize()):
                    raise CheckError('Dimensions changed')
                MB, CB = rigid_from_file(parse_jpl(out), intrB)
                gB.add(tag, p, q_ms, mrcal_project(to_cam(MB, CB, p), lmB, intrB), TOL_PX)
            except Exception as e:
                gB.fail('{}: {}'.format(tag, e))

            if not jpl_type_line:
                continue
            # The same file as JPL type 1 / type 2 (mrcal 2.2 cannot read these itself).
            try:
                with open(path) as f:
                    text = f.read()
                text, n = re.subn(r'(?m)^Model = CAHVORE3,[0-9.]+ = general$',
                                  'Model = ' + jpl_type_line, text)
                if n != 1:
                    raise CheckError('no CAHVORE3 Model line in mrcal\'s file')
                tpath = path.replace(ext, '_{}{}'.format(tname, ext))
                with open(tpath, 'w') as f:
                    f.write(text)
                q_mst = ms.project(tpath, p)
                gAt.add(tag, p, q_mst, q_ref, TOL_PX)
            except Exception as e:
                gAt.fail('{}: {}'.format(tag, e))
                continue
            try:
                out = os.path.join(tmp, 'moved_' + os.path.basename(tpath))
                ms.move_identity(tpath, out, True)
                with open(out) as f:
                    model_line = [l.strip() for l in f if l.startswith('Model')]
                mB = read_with_mrcal(out)
                lmB, intrB = mB.intrinsics()
                if linearity(lmB) != float(L):
                    raise CheckError('mrcal read mastsim\'s --mrcal22 file ({}) as {}'.format(
                        model_line[0] if model_line else 'no Model line', lmB))
                MB, CB = rigid_from_file(parse_jpl(out), intrB)
                gBt.add(tag, p, q_mst, mrcal_project(to_cam(MB, CB, p), lmB, intrB), TOL_PX)
            except Exception as e:
                gBt.fail('{}: {}'.format(tag, e))
        fmt = lambda x: '{:.2g} px'.format(x) if np.isfinite(x) else 'NaN (theta out of bounds)'
        gA.info = ('info: rigid step with mrcal\'s own rt extrinsics instead: max {}, {} for the '
                   'model rotated by pi - 1e-5'.format(*map(fmt, rt_info)))


# ---------------------------------------------------------------------------------------------
# Flight models

def flight_lens(fields):
    """Lens model for mrcal from a CAHV/CAHVOR file by cmod_cahv_internal (section 2.3) and
    section 7.3 (fx = hs, fy = vs, cx = hc, cy = vc; alpha, beta of O in the camera axes
    M = [H' V' A]; R copied). Returns (lensmodel, intrinsics, M, theta)."""
    A, H, V = fields['A'], fields['H'], fields['V']
    hs, hc, vs, vc, Hp, Vp, theta = jpl_internal(A, H, V)
    M = np.column_stack((Hp, Vp, A))
    if 'R' not in fields or np.linalg.norm(fields['R']) < 1e-8:
        # As mrcal's reader: R = 0 is exactly CAHV.
        return 'LENSMODEL_PINHOLE', np.array((hs, vs, hc, vc)), M, theta
    o = M.T @ fields['O']
    alpha = math.atan2(o[0], o[2])
    beta = math.asin(o[1])
    return ('LENSMODEL_CAHVOR', np.array((hs, vs, hc, vc, alpha, beta, *fields['R'])), M,
            theta)


def flight_bound(fields, theta, lensmodel, intr, pcam):
    """Per-point tolerance for a skewed CAHVOR model evaluated by mrcal in the skewed frame.

    mrcal evaluates the distortion with the metric of the camera coordinates
    p = (H'.d, V'.d, A.d), whose Gram matrix differs from the identity by H'.V' = cos(theta)
    (off-diagonal) and |A|^2 - 1 (diagonal), and with o = unit(M^T O) while JPL uses O itself,
    |O| != 1. To first order this perturbs tau, omega and lambda by a relative
    kappa = |cos theta| + 2||A| - 1| + 2||O| - 1|, so the image error is at most about
    kappa * |distortion displacement| (mu lambda term) plus kappa * |mu| f |p|/p_z (the omega o
    term, mu includes rho0) plus kappa * |dmu/dtau| 2 tau (1 + tau) f |lambda|/p_z (change of
    tau). The pinhole (CAHV) part is exact (fx H' + cx A = H). SKEW_BOUND_FACTOR covers the
    neglected second-order terms and the factor between angles and pixels; with it the observed
    differences stay below ~10 % of the bound (printed)."""
    if lensmodel == 'LENSMODEL_PINHOLE':
        return np.full(len(pcam), TOL_PX), 0.0
    kappa = (abs(math.cos(theta)) + 2 * abs(np.linalg.norm(fields['A']) - 1)
             + 2 * abs(np.linalg.norm(fields['O']) - 1))
    fx, fy = intr[0], intr[1]
    a, b, r0, r1, r2 = intr[4:9]
    o = np.array((math.sin(a) * math.cos(b), math.sin(b), math.cos(a) * math.cos(b)))
    omega = pcam @ o
    n = np.linalg.norm(pcam, axis=1)
    tau = n ** 2 / omega ** 2 - 1
    lam = np.sqrt(np.maximum(tau, 0)) * np.abs(omega)
    mu = r0 + r1 * tau + r2 * tau ** 2
    dmu = r1 + 2 * r2 * tau
    f = max(fx, fy)
    pz = pcam[:, 2]
    disp = f * np.abs(mu) * lam / pz
    est = (disp + f * np.abs(mu) * n / pz + f * np.abs(dmu) * 2 * tau * (1 + tau) * lam / pz)
    return TOL_PX + SKEW_BOUND_FACTOR * kappa * est, kappa


def check_flight(ms, tmp, rng, groups, flight_dir):
    files = sorted(f for f in os.listdir(flight_dir) if f.endswith(('.cahvor', '.cahvore')))
    if not any(f.endswith('.cahvor') for f in files):
        g = groups.setdefault('flight', Group('flight models'))
        g.fail('no *.cahvor files in ' + flight_dir)
        return
    notes = {}
    skipped = []
    for name in files:
        path = os.path.join(flight_dir, name)
        fields = parse_jpl(path)
        if 'E' in fields:
            # CAHVORE: mrcal 2.2 projects JPL(C + unit(P - C)) (it normalises p before the theta
            # Newton loop, cahvor.md section 8), exact only for E = 0, and every CAHVORE flight
            # file has E != 0 (the skew bound below is also derived for CAHVOR only).
            skipped.append(name + ('' if np.any(fields['E'] != 0) else ' (E = 0)'))
            continue
        kind = 'CAHVOR' if 'R' in fields else 'CAHV'
        gA = groups.setdefault('FA ' + kind, Group('A flight ' + kind + ' (rigid step outside mrcal)'))
        gB = groups.setdefault('FB ' + kind, Group('B flight ' + kind + ' via mastsim move'))
        note = notes.setdefault(kind, {'ratio': 0.0, 'rt': 0.0})
        try:
            lm, intr, M, theta = flight_lens(fields)
            C = fields['C']
            W, H = fields['Dimensions']
            qpix = pixel_samples(rng, W, H, POINTS_PER_MODEL)
            p = points_from_pixels(rng, qpix, lm, intr, M, C)
            if len(p) < 0.9 * POINTS_PER_MODEL:
                raise CheckError('only {} usable points'.format(len(p)))
            pcam = to_cam(M, C, p)
            q_ref = mrcal_project(pcam, lm, intr)
            q_ms = ms.project(path, p)
            tol, kappa = flight_bound(fields, theta, lm, intr, pcam)
            d = compare(q_ms, q_ref)
            if kind != 'CAHV' and kappa > 0:
                note['ratio'] = max(note['ratio'],
                                    float(np.max((d - TOL_PX).clip(0) / (tol - TOL_PX))))
            gA.add('{} (kappa {:.2g})'.format(name, kappa), p, q_ms, q_ref, tol)
            gA.details.append('{}: theta + pi/2 = {:.2g} rad, |A| - 1 = {:.2g}, kappa {:.2g}: '
                              'max |dq| {:.3g} px, bound at that point {:.3g} px'.format(
                                  name, theta + math.pi / 2, np.linalg.norm(fields['A']) - 1,
                                  kappa, d.max(), tol[int(np.argmax(d))]))
            # Informational: mrcal's full model (its own extrinsics) on the same file.
            try:
                full = read_with_mrcal(path)
                lmf, intrf = full.intrinsics()
                with quiet_stderr():
                    q_full = mrcal_project(
                        mrcal.transform_point_rt(full.extrinsics_rt_fromref(), p), lmf, intrf)
                note['rt'] = max(note['rt'], float(np.max(compare(q_ms, q_full))))
            except Exception:
                note['rt'] = math.nan
        except Exception as e:
            gA.fail('{}: {}'.format(name, e))
            continue
        try:
            out = os.path.join(tmp, 'moved_' + name)
            ms.move_identity(path, out, False)
            mB = read_with_mrcal(out)
            lmB, intrB = mB.intrinsics()
            if not same_lensmodel(lmB, lm):
                raise CheckError('mrcal read mastsim\'s file as {}, expected {}'.format(
                    lmB, lm))
            fB = parse_jpl(out)
            MB, CB = rigid_from_file(fB, intrB)
            q_B = mrcal_project(to_cam(MB, CB, p), lmB, intrB)
            # Same file numbers; mrcal's reader takes hs = |H - hc A| instead of |A x H|, which
            # differ only through |A| != 1: same bound as direction A.
            tolB, _ = flight_bound(fB, jpl_internal(fB['A'], fB['H'], fB['V'])[6], lmB, intrB,
                                   to_cam(MB, CB, p))
            gB.add(name, p, q_ms, q_B, tolB)
        except Exception as e:
            gB.fail('{}: {}'.format(name, e))
    for kind, note in notes.items():
        g = groups['FA ' + kind]
        g.info = ('info: mrcal\'s own extrinsics (skew folded into rt) would give max {:.3g} px'
                  .format(note['rt']))
        if kind != 'CAHV':
            g.info = ('bound: 1e-6 + {:g} x first-order skew estimate, max |dq| reached {:.2g} of it; '
                      .format(SKEW_BOUND_FACTOR, note['ratio']) + g.info)
    groups['_skipped'] = skipped


# ---------------------------------------------------------------------------------------------

def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--mastsim', required=True, help='path to the mastsim executable')
    ap.add_argument('--flight-dir', default=FLIGHT_DIR,
                    help='folder of real model files (default: %(default)s)')
    ap.add_argument('--keep', metavar='DIR', help='write the model files to DIR and keep them')
    ap.add_argument('--verbose', action='store_true', help='print the worst point of each group')
    args = ap.parse_args()
    if not (os.path.isfile(args.mastsim) and os.access(args.mastsim, os.X_OK)):
        print('mastsim executable not found: ' + args.mastsim, file=sys.stderr)
        return 1
    t0 = time.time()
    rng = np.random.default_rng(SEED)
    ms = Mastsim(os.path.abspath(args.mastsim))
    groups = {}
    with tempfile.TemporaryDirectory(prefix='mrcal_crosscheck_') as tmpdir:
        tmp = args.keep or tmpdir
        os.makedirs(tmp, exist_ok=True)
        try:
            check_random(ms, tmp, rng, groups)
        except CheckError as e:
            groups.setdefault('random', Group('random models')).fail(str(e))
        try:
            check_flight(ms, tmp, rng, groups, args.flight_dir)
        except CheckError as e:
            groups.setdefault('flight', Group('flight models')).fail(str(e))
    skipped = groups.pop('_skipped', [])
    passed = failed = 0
    for key in groups:
        g = groups[key]
        status = 'ok' if g.ok else 'FAIL'
        print('{:4s} {:44s} models {:3d}  points {:5d}  max |dq| {:.3e} px{}'.format(
            status, g.name, g.models, g.points, g.max_dq, ('  (' + g.info + ')') if g.info else ''))
        for e in g.errors[:5]:
            print('       ' + e)
        if len(g.errors) > 5:
            print('       ... {} more'.format(len(g.errors) - 5))
        if args.verbose:
            for line in g.details:
                print('       ' + line)
        if args.verbose and g.worst:
            label, p, a, b = g.worst
            print('       worst: {} p = {} mastsim {} mrcal {}'.format(
                label, np.array2string(p, precision=12), np.array2string(a, precision=10),
                np.array2string(b, precision=10)))
        passed += g.ok
        failed += not g.ok
    if skipped:
        print('skipped (CAHVORE flight files; mrcal 2.2 is not exact for them when E != 0): '
              + ', '.join(skipped))
    print('({} mastsim runs, {:.1f} s)'.format(ms.calls, time.time() - t0))
    print('{} passed, {} failed'.format(passed, failed))
    return 0 if failed == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
