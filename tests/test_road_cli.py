"""`suspension-fatigue road`: CSV, self-check JSON, plot, parameter resolution, errors."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from suspension_fatigue.cli import main
from suspension_sim.road import RoadProfileSource

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'thesis_vehicle.yaml'


def test_road_csv_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / 'road.csv', tmp_path / 'road.png'
    rc = main(['road', '--class', 'C', '--speed-kmh', '60', '--duration', '120', '--dt', '0.005',
               '--seed', '1', '--out', str(out), '--plot', str(png), '--json'])
    assert rc == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    lines = out.read_text().splitlines()
    assert lines[0] == 't,z_fl,z_fr,z_rl,z_rr,zd_fl,zd_fr,zd_rl,zd_rr'
    data = np.loadtxt(out, delimiter=',', skiprows=1)
    assert data.shape == (24000, 9)
    ref = RoadProfileSource({'road_class': 'C', 'duration': 120.0, 'dt': 0.005, 'seed': 1})
    np.testing.assert_allclose(data, ref.next_block(24000).samples, rtol=1e-11, atol=1e-14)
    assert report['road_class'] == 'C' and report['samples'] == 24000
    assert abs(report['rms']['z_fl_error_pct']) < 10
    assert len(report['octave_bands']) == 8 and 'coherence_max_abs_error' in report
    assert png.stat().st_size > 10_000


def test_params_file_geometry_and_set(tmp_path, capsys):
    out = tmp_path / 'r.csv'
    rc = main(['road', '--params', str(CONFIG), '--input', 'bump', '--duration', '2',
               '--set', 'road_profile.amplitude=0.05', '--out', str(out), '--json'])
    assert rc == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report['peak_m']['z_fl'] == pytest.approx(0.05, rel=1e-3)


@pytest.mark.parametrize('argv, match', [
    (['--speed-kmh', '-5'], 'road_profile.speed_kmh'),
    (['--dt', '0'], 'road_profile.dt'),
    (['--duration', '0'], '--duration'),
    (['--speed-profile', '0,a'], '--speed-profile'),
    (['--set', 'road_profile.road_class=Q'], 'road_profile.road_class'),
    (['--set', 'road_profile.colour=red'], 'road_profile.colour'),
])
def test_bad_options_one_line_exit_2(tmp_path, capsys, argv, match):
    rc = main(['road', '--out', str(tmp_path / 'x.csv'), '--duration', '1'] + argv)
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
