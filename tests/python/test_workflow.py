"""The CLI's workflows from Python: make_dataset writes the CLI's bytes, read_calibration reads a
real calibration folder as its files say, handoff predictions written from Python are checked by
the scorer's reader and scored as an independent numpy computation of the same figures, and
Scene.export writes the CLI's .glb."""
import json
import os

import numpy as np
import pytest

import mastsim
from conftest import ROOT, cli

PLAN = {'mastsim_plan': 1, 'name': 'python-workflow', 'spp': 1, 'items': [
    {'id': 'a', 'cameras': ['hazcam_left'], 'tilt_rad': -0.35},
]}


def files_under(top):
    out = {}
    for d, _, names in os.walk(top):
        for n in names:
            p = os.path.join(d, n)
            with open(p, 'rb') as f:
                out[os.path.relpath(p, top)] = f.read()
    return out


def test_make_dataset_writes_the_clis_bytes(mastsim_exe, tmp_path):
    plan = str(tmp_path / 'plan.json')
    with open(plan, 'w') as f:
        json.dump(PLAN, f)
    summary = mastsim.make_dataset(str(tmp_path / 'py'), plan, seed=3, noise='rocky8')
    assert summary['finished'] and summary['items'] == 1 and summary['images'] == 1
    status, _, err = cli(mastsim_exe, ['dataset', '--plan', plan, '--out', str(tmp_path / 'cli'), '--seed', '3',
                                       '--noise', 'rocky8'])
    assert status == 0, err
    py, c = files_under(tmp_path / 'py'), files_under(tmp_path / 'cli')
    assert sorted(py) == sorted(c)
    differ = [k for k in py if py[k] != c[k]]
    assert differ == []
    ds = mastsim.read_dataset(str(tmp_path / 'py'))
    assert ds.profile == 'rocky8'


def test_make_dataset_refuses_like_the_cli(tmp_path):
    with pytest.raises(mastsim.InputError) as e:
        mastsim.make_dataset(str(tmp_path / 'x'), 'no-such-plan')
    assert 'no-such-plan' in str(e.value)
    with pytest.raises(mastsim.InputError) as e:
        mastsim.make_dataset(str(tmp_path / 'x'), 'camera-cal', noise='loud')
    assert e.value.source == 'noise'
    assert not (tmp_path / 'x').exists()


def unpack(seed, top):
    """A fuzz seed of the calibration reader is a real calibration folder, its files joined with
    '@@@ <name>' lines (fuzz/fuzz_files.hpp)."""
    with open(seed) as f:
        text = f.read()
    for chunk in text.split('@@@ ')[1:]:
        name, _, body = chunk.partition('\n')
        p = os.path.join(top, name)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, 'w') as f:
            f.write(body)


def test_read_calibration_holds_the_folders_files(tmp_path):
    unpack(os.path.join(ROOT, 'fuzz', 'corpus', 'calibration', 'calibration_0_no_covariance.txt'), str(tmp_path))
    cal = mastsim.read_calibration(str(tmp_path))
    with open(tmp_path / 'cameras.json') as f:
        cj = json.load(f)
    with open(tmp_path / 'mast.json') as f:
        mj = json.load(f)
    assert sorted(cal['cameras']) == sorted(cj['cameras'])
    rng = np.random.default_rng(2)
    for name, c in cal['cameras'].items():
        entry = cj['cameras'][name]
        assert c['mount'] == entry['mount']
        assert c['pan'] == entry['pan_rad'] and c['tilt'] == entry['tilt_rad']
        # The model is the folder's model file: the same projections.
        f = mastsim.read_model(str(tmp_path / entry['model']))
        p = rng.uniform([3, -1, -1], [6, 1, 1], (50, 3))
        assert np.array_equal(c['model_in_rover'].project(p), f.project(p))
        frame = cj['rover_frames'][entry['rover_frame']]['rover_from_station']
        t = c['rover_from_station']
        assert np.allclose(t[:3, :3], np.array(frame['rotation']), rtol=0, atol=1e-15)
        assert np.allclose(t[:3, 3], np.array(frame['translation']), rtol=0, atol=1e-15)
        assert c['cross_covariance'] == {}  # this folder has no cameras_covariance.json
    m = cal['mast']
    assert m['params'] == mj['params']
    assert np.array_equal(np.asarray(m['covariance']), np.array(mj['covariance']))
    assert np.array_equal(m['translation'], mj['translation_m'])
    assert np.array_equal(m['rotation'], mj['rotation_rad'])
    assert sorted(m['model_in_masthead']) == ['navcam_left', 'navcam_right']
    assert m['body_in_rover'] == {}  # no body camera placed in the mast session's frame
    # A broken mast.json: the CLI's message, naming the file.
    mj.pop('params')
    with open(tmp_path / 'mast.json', 'w') as f:
        json.dump(mj, f)
    with pytest.raises(mastsim.InputError) as e:
        mastsim.read_calibration(str(tmp_path))
    assert e.value.source.endswith('mast.json')


@pytest.fixture()
def benchmark(tmp_path):
    """A hand-written handoff benchmark folder: three targets, their truth in two next cameras."""
    d = tmp_path / 'D'
    (d / 'truth').mkdir(parents=True)
    (d / 'targets.csv').write_text('target,kind,left_u,left_v,right_u,right_v\n'
                                   'it/a,rock,10,20,5,20\nit/b,terrain,30,40,25,40\nit/c,tape,50,60,45,60\n')
    rows = ['target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible']
    truth = {}
    for k, t in enumerate(['it/a', 'it/b', 'it/c']):
        for cam in ['navcam_left', 'navcam_right']:
            u, v = 100.25 + 37 * k, 200.5 + 11 * k + (cam == 'navcam_right')
            truth[(t, cam)] = (u, v)
            rows.append(f'{t},{cam},{u},{v},6,{k},0,6,10,60,5,1')
    (d / 'truth' / 'targets.csv').write_text('\n'.join(rows) + '\n')
    return d, truth


def test_predictions_from_python_are_scored_as_numpy_scores_them(benchmark, tmp_path):
    d, truth = benchmark
    keys = sorted(truth)
    rng = np.random.default_rng(7)
    err = rng.normal(0, 0.7, (len(keys), 2))
    u = np.array([truth[k][0] for k in keys]) + err[:, 0]
    v = np.array([truth[k][1] for k in keys]) + err[:, 1]
    status = ['ok'] * len(keys)
    status[1] = 'low_score'
    u[1] = v[1] = np.nan
    path = tmp_path / 'mine.csv'
    n = mastsim.write_handoff_predictions(str(path), [k[0] for k in keys], [k[1] for k in keys], u, v, status,
                                          score=np.linspace(0.5, 1, len(keys)), dataset=str(d))
    assert n == len(keys) and path.exists()
    report = mastsim.score_handoff(str(d), [str(path)], str(tmp_path / 'R'))
    assert (tmp_path / 'R' / 'report.json').exists()
    for cam in ['navcam_left', 'navcam_right']:
        rows = [i for i, k in enumerate(keys) if k[1] == cam and status[i] == 'ok']
        norms = np.hypot(err[rows, 0], err[rows, 1])
        got = report['methods']['mine'][cam]
        assert got['n'] == 3
        assert got['n_failures'] == 3 - len(rows)
        assert got['median_px'] == pytest.approx(np.median(norms), abs=1e-9)
        assert got['rms_px'] == pytest.approx(np.sqrt(np.mean(norms ** 2)), abs=1e-9)
        assert got['bias_px'] == pytest.approx(err[rows].mean(axis=0).tolist(), abs=1e-9)


def test_bad_predictions_are_refused_and_leave_no_file(benchmark, tmp_path):
    d, _ = benchmark
    path = tmp_path / 'bad.csv'
    with pytest.raises(mastsim.InputError) as e:
        mastsim.write_handoff_predictions(str(path), ['it/a'], ['pancam_left'], [1.0], [2.0], ['ok'], dataset=str(d))
    assert str(e.value).startswith(str(path))
    assert 'pancam_left' in str(e.value)
    assert not path.exists()
    with pytest.raises(mastsim.InputError):  # ok without a pixel
        mastsim.write_handoff_predictions(str(path), ['it/a'], ['navcam_left'], [np.nan], [2.0], ['ok'], dataset=str(d))
    assert not path.exists()
    with pytest.raises(ValueError):
        mastsim.write_handoff_predictions(str(path), ['it/a', 'it/b'], ['navcam_left'], [1.0], [2.0], ['ok'])


def test_scene_export_writes_the_clis_glb(mastsim_exe, tmp_path):
    flags = dict(texel=0.004, terrain_texel=0.1, supersample=2)
    summary = mastsim.Scene().export(str(tmp_path / 'py.glb'), pan=0.2, tilt=-0.3, **flags)
    status, out, err = cli(mastsim_exe, ['scene', 'export', '--out', str(tmp_path / 'cli.glb'), '--pan', '0.2',
                                         '--tilt', '-0.3', '--texel', '0.004', '--terrain-texel', '0.1',
                                         '--supersample', '2'])
    assert status == 0, err
    assert (tmp_path / 'py.glb').read_bytes() == (tmp_path / 'cli.glb').read_bytes()
    assert summary['triangles'] == json.loads(out)['triangles']
    with pytest.raises(mastsim.InputError):
        mastsim.Scene().export(str(tmp_path / 'x.glb'), texel=0)
    assert not (tmp_path / 'x.glb').exists()
