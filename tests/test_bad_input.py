"""One line for every bad input (issue 13): a table of bad inputs, one or more per subcommand.

Each case runs ``suspension_fatigue.cli.main(argv)`` in-process (the working directory is a
fresh copy of a directory of bad and good input files) and asserts: exit code 2, exactly one
line on stderr that names the bad option, field or file, no traceback, and a directory listing
(names, sizes, modification times) unchanged: nothing deleted, nothing half-written, no output
directory created. A few cases run again as subprocesses (the console script as a user runs
it), and a closed stdout pipe (``info BAG | head -1``) ends quietly with exit code 141.

Degenerate signals (constant, near-constant, a step) give a defined spectral result with a
note instead of an exception.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from suspension_fatigue.cli import EXIT_BROKEN_PIPE, main
from suspension_fatigue.config import default_params_path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, '-c', 'import sys; from suspension_fatigue.cli import main; '
                             'sys.exit(main())']
F64 = 'std_msgs/msg/Float64MultiArray'


def _write_bag(path: Path, blocks: int = 30) -> None:
    from msg_tools.bag import BagWriter, qos_profile
    from msg_tools.blocks import to_block
    from rclpy.serialization import serialize_message
    with BagWriter(path) as bag:
        bag.add_topic('/road/profile', F64, [qos_profile()])
        for i in range(blocks):
            t = (i * 50 + np.arange(50)) * 1e-3
            msg = to_block(np.column_stack([t, np.sin(t)]), ('t', 'z'))
            bag.write('/road/profile', serialize_message(msg), i * 50_000_000)


@pytest.fixture(scope='module')
def inputs(tmp_path_factory) -> Path:
    """A directory of bad (and a few good) input files, built once and copied per case."""
    d = tmp_path_factory.mktemp('inputs')
    rng = np.random.default_rng(13)
    (d / 'binary.yaml').write_bytes(b'\xff\xfe\x00\x81' + rng.bytes(2000))
    (d / 'nul.yaml').write_bytes(b'road_profile:\n  ros__parameters: {dt: 0.001}\n\x00\x00')
    (d / 'list.yaml').write_text('- road_profile\n- vehicle_sim\n')
    (d / 'empty.yaml').write_text('')
    (d / 'badyaml.yaml').write_text('road_profile: [unclosed\n')
    (d / 'scalar.yaml').write_text('42\n')
    (d / 'mat_list.yaml').write_text('- ultimate_strength: 1\n')
    (d / 'good_params.yaml').write_text(default_params_path().read_text())
    (d / 'x.mcap').write_bytes(rng.bytes(3000))
    (d / 'notbag').mkdir()
    (d / 'notbag' / 'readme.txt').write_text('not a bag\n')
    (d / 'binmeta').mkdir()
    (d / 'binmeta' / 'metadata.yaml').write_bytes(rng.bytes(500))
    _write_bag(d / 'good')
    _write_bag(d / 'trunc')
    (mc,) = (d / 'trunc').glob('*.mcap')
    with open(mc, 'r+b') as f:
        f.truncate(mc.stat().st_size // 2)
    (d / 'ok.csv').write_text('t,s\n0,1\n0.001,2\n0.002,-1\n')
    (d / 'blank.csv').write_text('t,s\n0,1\n0.001,2\n\n0.002,-1\n0.003,3\n')
    (d / 'spaces.csv').write_text('s\n1\n2\n   \n3\n')
    (d / 'ragged.csv').write_text('t,s\n0,1\n0.001,2,7\n0.002,-1\n')
    (d / 'short.csv').write_text('t,s\n0,1\n0.001\n0.002,-1\n')
    (d / 'text.csv').write_text('t,s\n0,1\n0.001,two\n0.002,-1\n')
    (d / 'inf.csv').write_text('s\n1\n2\ninf\n')
    (d / 'header_only.csv').write_text('t,s\n')
    (d / 'empty.csv').write_text('')
    (d / 'only_time.csv').write_text('t\n0\n0.001\n')
    (d / 'jump.csv').write_text('t,s\n0,1\n0.001,2\n0.005,-1\n0.006,3\n')
    (d / 'bin.csv').write_bytes(b'\x89PNG\r\n\x1a\n' + rng.bytes(4000))
    (d / 'nul.csv').write_bytes(b's\n1\n2\x00\n3\n')
    return d


#: (id, argv, what the one line must name). Paths are relative to the case's directory.
CASES = [
    # run: parameters and params files
    ('run-unknown-material', ['run', '--set', 'fatigue.material=UNOBTAINIUM', '--out', 'o'],
     'fatigue.material'),
    ('run-material-binary-file', ['run', '--set', 'fatigue.material=binary.yaml', '--out', 'o'],
     'binary.yaml'),
    ('run-material-yaml-list', ['run', '--set', 'fatigue.material=mat_list.yaml', '--out', 'o'],
     'mat_list.yaml'),
    ('run-unknown-key', ['run', '--set', 'fatigue.no_such_key=1', '--out', 'o'],
     'fatigue.no_such_key'),
    ('run-unknown-section', ['run', '--set', 'nobody.x=1', '--out', 'o'], 'nobody'),
    ('run-bad-type', ['run', '--set', 'vehicle_sim.body_mass=heavy', '--out', 'o'],
     'vehicle_sim.body_mass'),
    ('run-out-of-range', ['run', '--set', 'road_profile.dt=-1', '--out', 'o'],
     'road_profile.dt'),
    ('run-bad-choice', ['run', '--set', 'road_profile.input=teleport', '--out', 'o'],
     'road_profile.input'),
    ('run-set-syntax', ['run', '--set', 'nodot', '--out', 'o'], '--set'),
    ('run-binary-params', ['run', '--params', 'binary.yaml', '--out', 'o'], 'binary.yaml'),
    ('run-nul-params', ['run', '--params', 'nul.yaml', '--out', 'o'], 'nul.yaml'),
    ('run-list-params', ['run', '--params', 'list.yaml', '--out', 'o'], 'list.yaml'),
    ('run-empty-params', ['run', '--params', 'empty.yaml', '--out', 'o'], 'empty.yaml'),
    ('run-scalar-params', ['run', '--params', 'scalar.yaml', '--out', 'o'], 'scalar.yaml'),
    ('run-invalid-yaml', ['run', '--params', 'badyaml.yaml', '--out', 'o'], 'badyaml.yaml'),
    ('run-missing-params', ['run', '--params', 'missing.yaml', '--out', 'o'], 'missing.yaml'),
    ('run-params-directory', ['run', '--params', 'notbag', '--out', 'o'], 'notbag'),
    ('run-negative-duration', ['run', '--duration', '-1', '--out', 'o'], '--duration'),
    ('run-bad-processes', ['run', '--processes', 'three', '--out', 'o'], '--processes'),
    ('run-bad-location', ['run', '--location', 'roof', '--out', 'o'], '--location'),
    ('run-duration-not-number', ['run', '--duration', 'long', '--out', 'o'], '--duration'),
    # demo
    ('demo-binary-params', ['demo', '--params', 'binary.yaml', '--out', 'o'], 'binary.yaml'),
    ('demo-negative-duration', ['demo', '--duration', '-3', '--out', 'o'], '--duration'),
    # study
    ('study-grid-text', ['study', '--grid', 'abc', '--out', 'o'], '--grid'),
    ('study-grid-one-number', ['study', '--grid', '4', '--out', 'o'], '--grid'),
    ('study-list-params', ['study', '--params', 'list.yaml', '--out', 'o'], 'list.yaml'),
    ('study-unknown-material', ['study', '--set', 'fatigue.material=UNOBTAINIUM', '--out', 'o'],
     'fatigue.material'),
    # replay
    ('replay-random-mcap', ['replay', 'x.mcap', '--params', 'good_params.yaml'], 'x.mcap'),
    ('replay-truncated-bag', ['replay', 'trunc', '--params', 'good_params.yaml'], 'trunc'),
    ('replay-not-a-bag', ['replay', 'notbag', '--params', 'good_params.yaml'], 'notbag'),
    ('replay-missing-bag', ['replay', 'nowhere', '--params', 'good_params.yaml'], 'nowhere'),
    ('replay-bad-from', ['replay', 'good', '--from', 'sky'], '--from'),
    ('replay-binary-params', ['replay', 'good', '--params', 'binary.yaml'], 'binary.yaml'),
    # info
    ('info-random-mcap', ['info', 'x.mcap'], 'x.mcap'),
    ('info-truncated-bag', ['info', 'trunc'], 'trunc'),
    ('info-not-a-bag', ['info', 'notbag'], 'notbag'),
    ('info-binary-metadata', ['info', 'binmeta'], 'binmeta'),
    ('info-missing', ['info', 'nowhere'], 'nowhere'),
    ('info-csv-as-bag', ['info', 'ok.csv'], 'ok.csv'),
    # recover
    ('recover-random-mcap', ['recover', 'x.mcap'], 'x.mcap'),
    ('recover-not-a-bag', ['recover', 'notbag'], 'notbag'),
    ('recover-missing', ['recover', 'nowhere'], 'nowhere'),
    ('recover-out-is-a-file', ['recover', 'good', '--out', 'ok.csv'], '--out'),
    ('recover-in-place-and-out', ['recover', 'good', '--in-place', '--out', 'o'], '--in-place'),
    ('report-out-is-a-file', ['report', 'good', '--out', 'ok.csv'], '--out'),
    ('replay-no-params-beside', ['replay', 'good'], 'params'),
    ('run-bad-domain-id', ['run', '--domain-id', '999', '--out', 'o'], '--domain-id'),
    ('demo-bad-domain-id', ['demo', '--domain-id', '-1', '--out', 'o'], '--domain-id'),
    ('info-json-random-mcap', ['info', '--json', 'x.mcap'], 'x.mcap'),
    # report
    ('report-random-mcap', ['report', 'x.mcap', '--out', 'o'], 'x.mcap'),
    ('report-truncated-bag', ['report', 'trunc', '--out', 'o'], 'trunc'),
    # model, modes
    ('model-binary-params', ['model', '--params', 'binary.yaml'], 'binary.yaml'),
    ('model-bad-value', ['model', '--set', 'vehicle_sim.body_mass=-1'], 'vehicle_sim.body_mass'),
    ('modes-list-params', ['modes', '--params', 'list.yaml'], 'list.yaml'),
    ('modes-bad-model', ['modes', '--set', 'vehicle_sim.model=bicycle'], 'vehicle_sim.model'),
    # road
    ('road-bad-class', ['road', '--class', 'Z', '--out', 'r.csv'], '--class'),
    ('road-zero-duration', ['road', '--duration', '0', '--out', 'r.csv'], '--duration'),
    ('road-bad-input', ['road', '--set', 'road_profile.input=teleport', '--out', 'r.csv'],
     'road_profile.input'),
    ('road-empty-params', ['road', '--params', 'empty.yaml', '--out', 'r.csv'], 'empty.yaml'),
    ('road-out-is-a-directory', ['road', '--out', 'notbag'], '--out'),
    ('road-out-in-missing-dir', ['road', '--out', 'nodir/r.csv'], '--out'),
    ('road-plot-in-missing-dir', ['road', '--out', 'r.csv', '--plot', 'nodir/p.png'], '--plot'),
    ('modes-plot-in-missing-dir', ['modes', '--plot', 'nodir/m.png'], '--plot'),
    ('road-speed-profile', ['road', '--speed-profile', '0,a', '--out', 'r.csv'],
     '--speed-profile'),
    # damage
    ('damage-missing-file', ['damage', 'nowhere.csv', '--dt', '1'], 'nowhere.csv'),
    ('damage-directory', ['damage', 'notbag', '--dt', '1'], 'notbag'),
    ('damage-binary-file', ['damage', 'bin.csv', '--dt', '1'], 'bin.csv'),
    ('damage-nul-byte', ['damage', 'nul.csv', '--dt', '1'], 'nul.csv: line 3'),
    ('damage-blank-line', ['damage', 'blank.csv'], 'blank.csv: line 4: blank line'),
    ('damage-spaces-line', ['damage', 'spaces.csv', '--dt', '1'],
     'spaces.csv: line 4: blank line'),
    ('damage-ragged-row', ['damage', 'ragged.csv'], 'ragged.csv: line 3: expected 2 values'),
    ('damage-short-row', ['damage', 'short.csv'], 'short.csv: line 3: expected 2 values'),
    ('damage-text-number', ['damage', 'text.csv'], "text.csv: line 3: column 's': expected a "
                                                   "number, got 'two'"),
    ('damage-infinite-value', ['damage', 'inf.csv', '--dt', '1'], 'inf.csv: line 4'),
    ('damage-header-only', ['damage', 'header_only.csv'], 'header_only.csv'),
    ('damage-empty-file', ['damage', 'empty.csv', '--dt', '1'], 'empty.csv: line 1'),
    ('damage-missing-column', ['damage', 'ok.csv', '--column', 'sigma'], '--column'),
    ('damage-only-time-column', ['damage', 'only_time.csv'], '--column'),
    ('damage-time-jump', ['damage', 'jump.csv'], 'jump.csv: line 4: time step'),
    ('damage-zero-dt', ['damage', 'ok.csv', '--dt', '0'], '--dt'),
    ('damage-negative-dt', ['damage', 'ok.csv', '--dt', '-0.1'], '--dt'),
    ('damage-nan-dt', ['damage', 'ok.csv', '--dt', 'nan'], '--dt'),
    ('damage-zero-block-size', ['damage', 'ok.csv', '--block-size', '0'], '--block-size'),
    ('damage-negative-block-size', ['damage', 'ok.csv', '--block-size', '-5'], '--block-size'),
    ('damage-text-block-size', ['damage', 'ok.csv', '--block-size', 'big'], '--block-size'),
    ('damage-unknown-material', ['damage', 'ok.csv', '--material', 'UNOBTAINIUM'], '--material'),
    ('damage-binary-material', ['damage', 'ok.csv', '--material', 'binary.yaml'], 'binary.yaml'),
    ('damage-bad-mean-stress', ['damage', 'ok.csv', '--mean-stress', 'median'], '--mean-stress'),
    # the dispatcher
    ('unknown-subcommand', ['fly'], 'fly'),
    ('unknown-option', ['info', 'good', '--colour'], '--colour'),
]


def _listing(root: Path) -> dict:
    """Every path under ``root`` with its size and modification time."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (p.is_dir(), st.st_size, st.st_mtime_ns)
    return out


def _case_dir(inputs: Path, tmp_path: Path) -> Path:
    d = tmp_path / 'case'
    shutil.copytree(inputs, d)
    return d


def _check_one_line(code, err: str, names: str) -> None:
    lines = err.splitlines()
    assert code == 2, f'exit code {code}, stderr {err!r}'
    assert len(lines) == 1, f'expected one line on stderr, got {err!r}'
    assert 'Traceback' not in err and 'this is a bug' not in err, err
    assert names in lines[0], f'{names!r} not named in {lines[0]!r}'


@pytest.mark.parametrize('argv,names', [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line(argv, names, inputs, tmp_path, monkeypatch, capsys):
    d = _case_dir(inputs, tmp_path)
    monkeypatch.chdir(d)
    before = _listing(d)
    try:
        code = main(list(argv))
    except SystemExit as exc:              # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    _check_one_line(code, err, names)
    assert _listing(d) == before, 'the directory changed (files created, deleted or written)'


SUBPROCESS_CASES = ['run-unknown-material', 'run-binary-params', 'info-random-mcap',
                    'replay-truncated-bag', 'damage-blank-line', 'damage-zero-block-size',
                    'road-bad-class']


@pytest.mark.parametrize('case', SUBPROCESS_CASES)
@pytest.mark.subprocess
def test_bad_input_subprocess(case, inputs, tmp_path):
    (argv, names), = [c[1:] for c in CASES if c[0] == case]
    d = _case_dir(inputs, tmp_path)
    before = _listing(d)
    p = subprocess.run(CLI + list(argv), cwd=d, capture_output=True, text=True, timeout=120,
                       env={**os.environ, 'PYTHONPATH': str(ROOT)})
    _check_one_line(p.returncode, p.stderr, names)
    assert _listing(d) == before


@pytest.mark.subprocess
def test_closed_stdout_pipe_is_quiet(inputs, tmp_path):
    """``info BAG | head -1``: the reader goes away; no traceback, exit code 141."""
    d = _case_dir(inputs, tmp_path)
    p = subprocess.Popen(CLI + ['info', 'good'], cwd=d, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env={**os.environ, 'PYTHONPATH': str(ROOT)})
    p.stdout.close()                       # before the command writes anything
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=120) == EXIT_BROKEN_PIPE
    assert err == ''
    shell = subprocess.run(['bash', '-c', f'{sys.executable} -c "import sys; from '
                            'suspension_fatigue.cli import main; sys.exit(main())" info good '
                            '--json | head -c 10'], cwd=d, capture_output=True, text=True,
                           timeout=120, env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert shell.returncode == 0 and 'Traceback' not in shell.stderr, shell.stderr
    assert shell.stdout.startswith('{"path": ')


def test_unexpected_exception_is_one_line_bug_report(monkeypatch, capsys):
    from suspension_fatigue.commands import info

    def boom(args):
        raise RuntimeError('something\nbroke')
    monkeypatch.setattr(info, 'run', boom)
    monkeypatch.delenv('SUSPENSION_FATIGUE_TRACEBACK', raising=False)
    assert main(['info', 'x']) == 3
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'this is a bug, please report it' in err
    assert 'RuntimeError: something broke' in err


# -- degenerate signals: a defined result and a note, not an exception -----------------------

def _mat():
    from fatigue_node.materials import load_material
    return load_material('AISI1040')


@pytest.mark.parametrize('kind', ['constant', 'round-off', 'one-bin', 'step'])
def test_spectral_cross_check_of_degenerate_signals(kind):
    from fatigue_node.spectral import StreamingWelch, dirlik_damage, spectral_cross_check
    n, fs = 8192, 1000.0
    t = np.arange(n) / fs
    x = {'constant': np.full(n, 50e6),
         'round-off': 50e6 + 1e-8 * np.sin(2 * np.pi * 7 * t),
         'one-bin': np.zeros(n),
         'step': np.where(t < 4.0, 0.0, 1e6)}[kind]
    w = StreamingWelch(1, fs, 1024)
    w.process(x[:, None])
    f, G, mean = w.frequencies, w.psd()[:, 0], float(w.mean()[0])
    if kind == 'one-bin':                  # all the power in one frequency bin
        G = np.zeros_like(G)
        G[5] = 1e12
    res = spectral_cross_check(f, G, n / fs, _mat(), mean)
    assert set(res) == {'dirlik_damage', 'narrow_band_damage', 'spectral_note'}
    assert res['narrow_band_damage'] is not None and math.isfinite(res['narrow_band_damage'])
    if kind in ('constant', 'round-off'):
        assert res['dirlik_damage'] == 0.0 and res['narrow_band_damage'] == 0.0
        assert res['spectral_note'].startswith('not applicable: constant stress')
    elif kind == 'one-bin':
        assert res['dirlik_damage'] is None
        assert res['spectral_note'].startswith('not applicable: Dirlik parameters undefined')
        assert math.isnan(dirlik_damage(f, G, n / fs, _mat()))
    else:                                   # a step: a varying stress, Dirlik defined or noted
        assert res['dirlik_damage'] is None or math.isfinite(res['dirlik_damage'])


def test_dirlik_undefined_moments_give_a_note():
    """Moments with x_m = gamma^2 (D1 = 0: Dirlik's Q divides by zero) and the near-constant
    moments of a pothole run's first blocks (which raised ZeroDivisionError).
    """
    from fatigue_node.spectral import dirlik_damage, spectral_cross_check
    d1_zero = {0: 1e12, 1: 0.5e12, 2: 0.5e12, 4: 0.5e12}
    res = spectral_cross_check(None, None, 10.0, _mat(), 0.0, moments=d1_zero)
    assert res['dirlik_damage'] is None and res['narrow_band_damage'] > 0
    assert 'D1' in res['spectral_note'] or 'division' in res['spectral_note']
    pothole = {0: 1.8295911660692887e-17, 1: 8.933550615572697e-18,
               2: 8.724170523020212e-18, 4: 8.320017359752857e-18}
    assert dirlik_damage(None, None, 2.0, _mat(), 0.0, moments=pothole) == 0.0
    res = spectral_cross_check(None, None, 2.0, _mat(), 0.0, moments=pothole)
    assert res['spectral_note'].startswith('not applicable: constant stress')


def test_pothole_run_completes(ros_env, tmp_path, capsys):
    """`run --set road_profile.input=pothole` (was: ZeroDivisionError in the Dirlik check)."""
    import json
    out = tmp_path / 'pothole'
    assert main(['run', '--set', 'road_profile.input=pothole', '--duration', '2',
                 '--out', str(out), '--no-progress', '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary is not None and (out / 'summary.json').is_file()
