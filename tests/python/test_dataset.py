"""mastsim.read_dataset: a small dataset made by `mastsim dataset`, read as a solver reads it, against
its own files (joints.csv, total_station.csv, items/, the PNGs), and a broken one refused with the
CLI's message."""
import csv
import json
import os
import shutil

import cv2
import numpy as np
import pytest

import mastsim
from conftest import cli

PLAN = {'mastsim_plan': 1, 'name': 'python-test', 'spp': 1, 'items': [
    {'id': 'a', 'cameras': ['navcam_left', 'navcam_right'], 'tilt_rad': -0.35},
    {'id': 'b', 'cameras': ['navcam_left'], 'pan_rad': 0.2, 'tilt_rad': -0.3},
]}


@pytest.fixture(scope='module')
def dataset_dir(mastsim_exe, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('dataset')
    plan = str(tmp / 'plan.json')
    with open(plan, 'w') as f:
        json.dump(PLAN, f)
    out = str(tmp / 'ds')
    status, _, err = cli(mastsim_exe, ['dataset', '--plan', plan, '--out', out, '--seed', '5'])
    assert status == 0, err
    return out


def test_dataset_matches_its_files(dataset_dir):
    d = mastsim.read_dataset(dataset_dir)
    assert (d.plan, d.seed, d.noise, d.profile, d.has_truth) == ('python-test', 5, True, 'default', True)
    assert [it['id'] for it in d.items] == ['a', 'b']
    assert {c['name'] for c in d.cameras} >= {'navcam_left', 'navcam_right', 'hazcam_left'}
    assert d.prisms_cad.shape[1] == 3 and len(d.prisms_cad) >= 3
    with open(os.path.join(dataset_dir, 'joints.csv')) as f:
        joints = {(r['item'], r['camera']): (float(r['pan_rad']), float(r['tilt_rad'])) for r in csv.DictReader(f)}
    with open(os.path.join(dataset_dir, 'total_station.csv')) as f:
        shots = list(csv.DictReader(f))
    for it, planned in zip(d.items, PLAN['items']):
        assert it['cameras'] == planned['cameras']
        # Encoder readings: the joints' log, exactly (17 significant digits in the CSV).
        assert (it['pan'], it['tilt']) == joints[(it['id'], it['cameras'][0])]
        mine = [s for s in shots if s['item'] == it['id']]
        assert [s['target'] for s in it['shots']] == [s['target'] for s in mine]
        for s, r in zip(it['shots'], mine):
            np.testing.assert_array_equal(s['xyz_in_station'], [float(r['x_m']), float(r['y_m']), float(r['z_m'])])
        with open(os.path.join(dataset_dir, 'items', it['id'] + '.json')) as f:
            record = json.load(f)
        assert [b['name'] for b in it['boards']] == [b['name'] for b in record['boards']]
        for cam in it['cameras']:
            path = str(d.image_path(it['id'], cam))
            assert os.path.samefile(path, os.path.join(dataset_dir, 'images', it['id'], cam + '.png'))
            image = d.image(it['id'], cam)
            assert image.dtype == np.uint16 and image.shape == (768, 1024)
            np.testing.assert_array_equal(image, cv2.imread(path, cv2.IMREAD_UNCHANGED))
    with pytest.raises(mastsim.InputError, match="has no image of 'navcam_right'"):
        d.image('b', 'navcam_right')


def test_broken_dataset_raises_cli_message(mastsim_exe, dataset_dir, tmp_path):
    broken = str(tmp_path / 'broken')
    shutil.copytree(dataset_dir, broken)
    with open(os.path.join(broken, 'joints.csv'), 'a') as f:
        f.write('b,navcam_left,zero,0\n')
    status, _, err = cli(mastsim_exe, ['calibrate', 'cameras', broken, '--out', str(tmp_path / 'cal')])
    assert status == 2 and err.startswith('mastsim: ') and err.count('\n') == 1
    with pytest.raises(mastsim.InputError) as info:
        mastsim.read_dataset(broken)
    assert 'mastsim: ' + str(info.value) + '\n' == err
    assert info.value.source.endswith('joints.csv') and info.value.line > 0
