"""Output directories: nothing the tool did not create is ever deleted (msg_tools.outdir and
every command that writes a directory), crash-safe metadata, recover and replay of a killed run.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from msg_tools.errors import OutputDirError
from msg_tools.outdir import (BAG_OUTPUTS, DEMO_OUTPUTS, PLOT_OUTPUTS, STUDY_OUTPUTS, OutputDir,
                              check_target, final_name, foreign_entry)
from suspension_fatigue.cli import main


def _tree(root: Path):
    """Every path under ``root`` (relative), with file contents: a snapshot to compare."""
    out = {}
    for p in sorted(root.rglob('*')):
        out[str(p.relative_to(root))] = p.read_bytes() if p.is_file() else None
    return out


def _own_file(d: Path, kind: str) -> Path:
    """Give directory ``d`` a file of its own: ``notes.txt``, a ``.git/``, ``plots/notes.txt``
    or a previous run's outputs plus ``notes.txt``.
    """
    if kind == 'outputs+notes':                   # a previous output and a file of the user
        _fake_run_output(d)
        kind = 'notes'
    d.mkdir(parents=True, exist_ok=True)
    if kind == 'notes':
        p = d / 'notes.txt'
    elif kind == 'git':
        (d / '.git').mkdir()
        p = d / '.git' / 'HEAD'
    else:                                   # a foreign file inside an output sub-directory
        (d / 'plots').mkdir()
        (d / 'plots' / 'road.png').write_bytes(b'png')
        p = d / 'plots' / 'notes.txt'
    p.write_text('mine, not the tool\'s\n')
    return p


def _fake_run_output(d: Path) -> None:
    d.mkdir(parents=True)
    for name in ('d_0.mcap', 'metadata.yaml', 'params.yaml', 'summary.json'):
        (d / name).write_text(name)
    (d / 'plots').mkdir()
    (d / 'plots' / 'road.png').write_bytes(b'png')


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# --------------------------------------------------------------------------------------------
# The rules (pure)
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize('case,reason', [
    ('cwd', 'is the working directory'),
    ('cwd_parent', 'is a parent of the working directory'),
    ('home', 'is the home directory'),
    ('home_parent', 'is a parent of the home directory'),
    ('root', 'is the root directory'),
    ('git', 'is a git repository'),
    ('file', 'is not a directory'),
    ('symlink', 'is a symbolic link'),
    ('nonempty', 'is not empty'),
    ('foreign', 'holds notes.txt'),
    ('foreign_nested', 'holds plots/notes.txt'),
    ('foreign_symlink', 'holds link.png'),
    ('under_a_file', 'is not a directory'),
])
def test_refusals_name_the_option_and_create_nothing(case, reason, tmp_path, monkeypatch):
    work = tmp_path / 'home' / 'user' / 'projects' / 'work'
    work.mkdir(parents=True)
    (work / 'keep.txt').write_text('x')
    monkeypatch.chdir(work)
    monkeypatch.setenv('HOME', str(tmp_path / 'home' / 'user'))
    overwrite = True
    target = {'cwd': Path('.'), 'cwd_parent': Path('..'), 'home': tmp_path / 'home' / 'user',
              'home_parent': tmp_path / 'home', 'root': Path('/')}.get(case, tmp_path / 'out')
    if case == 'git':
        _own_file(target, 'git')
    elif case == 'file':
        target.write_text('a file')
    elif case == 'symlink':
        (tmp_path / 'real').mkdir()
        target.symlink_to(tmp_path / 'real')
    elif case == 'nonempty':
        _fake_run_output(target)
        overwrite = False
    elif case == 'foreign':
        _fake_run_output(target)
        _own_file(target, 'notes')
    elif case == 'foreign_nested':
        target.mkdir()
        _own_file(target, 'nested')
    elif case == 'under_a_file':
        (tmp_path / 'afile').write_text('x')
        target = tmp_path / 'afile' / 'sub' / 'out'
    elif case == 'foreign_symlink':
        _fake_run_output(target)
        (target / 'link.png').symlink_to(work / 'keep.txt')
    before = _tree(tmp_path) if case not in ('root',) else None
    with pytest.raises(OutputDirError) as e:
        OutputDir(target, option='--out', overwrite=overwrite)
    msg = str(e.value)
    assert msg.startswith('parameter --out: ') and reason in msg and '\n' not in msg
    if before is not None:
        assert _tree(tmp_path) == before          # nothing created, nothing deleted


def test_layouts():
    assert final_name('corner.partial-4242') == 'corner'
    assert final_name('corner.partial-4242-3') == 'corner'
    assert final_name('corner.recovered') == 'corner.recovered'
    assert 'plots' in BAG_OUTPUTS and PLOT_OUTPUTS == {'*.png': None}
    assert set(STUDY_OUTPUTS) >= {'study.csv', 'study.json', 'study.md'}
    assert DEMO_OUTPUTS['bag_corner'] is BAG_OUTPUTS


def test_demo_layout_recognised(tmp_path):
    d = tmp_path / 'demo'
    _fake_run_output(d / 'bag_corner')
    (d / 'plots').mkdir()
    (d / 'plots' / 'life_per_location.png').write_bytes(b'png')
    (d / 'life_table.md').write_text('|')
    (d / 'demo.json').write_text('{}')
    assert foreign_entry(d, DEMO_OUTPUTS) is None
    (d / 'bag_corner' / 'notes.txt').write_text('x')
    assert foreign_entry(d, DEMO_OUTPUTS) == 'bag_corner/notes.txt'


def test_commit_new_empty_and_replace(tmp_path):
    # new target (with missing parents)
    out = OutputDir(tmp_path / 'runs' / 'a')
    with out as staging:
        assert staging == tmp_path / 'runs' / f'a.partial-{os.getpid()}'
        (staging / 'summary.json').write_text('1')
        assert out.commit() == tmp_path / 'runs' / 'a'
    assert sorted(p.name for p in (tmp_path / 'runs').iterdir()) == ['a']
    # an empty existing directory is used
    (tmp_path / 'empty').mkdir()
    out = OutputDir(tmp_path / 'empty')
    with out as staging:
        (staging / 'params.yaml').write_text('p')
        out.commit()
    assert (tmp_path / 'empty' / 'params.yaml').read_text() == 'p'
    # a previous output is replaced only with overwrite, and nothing else is left behind
    assert not check_target(tmp_path / 'new')
    assert check_target(tmp_path / 'runs' / 'a', overwrite=True)
    out = OutputDir(tmp_path / 'runs' / 'a', overwrite=True)
    with out as staging:
        (staging / 'summary.json').write_text('2')
        out.commit()
    assert (tmp_path / 'runs' / 'a' / 'summary.json').read_text() == '2'
    assert sorted(p.name for p in (tmp_path / 'runs').iterdir()) == ['a']


def test_commit_rechecks_a_target_changed_during_the_run(tmp_path):
    _fake_run_output(tmp_path / 'a')
    out = OutputDir(tmp_path / 'a', overwrite=True)
    with out:
        (tmp_path / 'a' / 'notes.txt').write_text('added while running')
        with pytest.raises(OutputDirError, match='changed during the run'):
            out.commit()
    assert (tmp_path / 'a' / 'notes.txt').exists() and (tmp_path / 'a' / 'd_0.mcap').exists()


def test_failure_discards_staging_interrupt_keeps_it(tmp_path):
    out = OutputDir(tmp_path / 'x' / 'y' / 'run')
    with pytest.raises(RuntimeError):
        with out as staging:
            (staging / 'params.yaml').write_text('p')
            raise RuntimeError('a node failed')
    assert not (tmp_path / 'x').exists()          # staging and the parents it made: gone
    out = OutputDir(tmp_path / 'run')
    with pytest.raises(KeyboardInterrupt):
        with out as staging:
            (staging / 'params.yaml').write_text('p')
            raise KeyboardInterrupt
    assert (staging / 'params.yaml').exists() and not (tmp_path / 'run').exists()


# --------------------------------------------------------------------------------------------
# Every command that writes a directory
# --------------------------------------------------------------------------------------------

def _bag_with_params(d: Path) -> Path:
    from suspension_fatigue.config import load_pipeline_params
    d.mkdir(parents=True, exist_ok=True)
    (d / 'params.yaml').write_text(load_pipeline_params(None).to_params_yaml())
    return d


COMMANDS = {
    'demo --out': lambda t, d: ['demo', '--out', str(d), '--duration', '2', '--no-progress'],
    'run --out --overwrite': lambda t, d: ['run', '--out', str(d), '--overwrite', '--duration',
                                           '2', '--no-progress'],
    'study --out': lambda t, d: ['study', '--out', str(d), '--duration', '2', '--workers', '1',
                                 '--no-progress'],
    'report --out': lambda t, d: ['report', str(_bag_with_params(t / 'bag')), '--out', str(d)],
    'replay --plot': lambda t, d: ['replay', str(_bag_with_params(t / 'bag')), '--plot',
                                   str(d), '--no-progress'],
    'recover --out': lambda t, d: ['recover', str(_crashed(t / 'bag')), '--out', str(d)],
}


def _crashed(d: Path) -> Path:
    from test_recover_cli import _crashed_bag
    _crashed_bag(d)
    return d


@pytest.mark.parametrize('kind', ['notes', 'git', 'nested', 'outputs+notes'])
@pytest.mark.parametrize('command', sorted(COMMANDS))
def test_a_directory_of_the_user_survives(command, kind, tmp_path, capsys):
    d = tmp_path / 'mine'
    own = _own_file(d, kind)
    before = _tree(d)
    assert main(COMMANDS[command](tmp_path, d)) == 2
    line = _one_error_line(capsys)
    assert ('--out' in line or '--plot' in line) and str(d) in line, line
    assert own.exists() and _tree(d) == before
    assert not [p for p in tmp_path.iterdir() if '.partial-' in p.name or '.old-' in p.name]


@pytest.mark.parametrize('command', ['run', 'demo', 'study'])
@pytest.mark.parametrize('where', ['.', '~'])
def test_cwd_and_home_refused(command, where, tmp_path, monkeypatch, capsys):
    home = tmp_path / 'home'
    (home / '.ssh').mkdir(parents=True)
    (home / '.ssh' / 'id_ed25519').write_text('secret')
    monkeypatch.setenv('HOME', str(home))
    monkeypatch.chdir(home if where == '~' else tmp_path)
    target = '.' if where == '.' else str(home)
    before = _tree(tmp_path)
    args = [command, '--out', target, '--duration', '2', '--no-progress']
    if command == 'run':
        args.append('--overwrite')
    assert main(args) == 2
    line = _one_error_line(capsys)
    assert 'parameter --out' in line and ('working directory' in line or 'home' in line)
    assert _tree(tmp_path) == before


def test_recover_in_place_keeps_the_users_file_and_the_original(tmp_path, capsys):
    from test_recover_cli import _crashed_bag
    bag = tmp_path / 'bag'
    _crashed_bag(bag)
    own = _own_file(bag, 'notes')
    original = (bag / 'bag_0.mcap').read_bytes()
    assert main(['recover', str(bag), '--in-place']) == 0
    assert own.exists()
    assert (bag / 'bag_0.mcap.orig').read_bytes() == original
    assert (bag / 'metadata.yaml').exists()
    # a second in-place recover would overwrite the kept original: refused
    assert main(['recover', str(bag), '--in-place']) == 2
    assert 'bag_0.mcap.orig' in _one_error_line(capsys)
    assert (bag / 'bag_0.mcap.orig').read_bytes() == original


def test_recover_default_writes_a_new_bag_carrying_the_metadata(tmp_path, capsys):
    from test_recover_cli import _crashed_bag
    staging = tmp_path / 'runs' / 'corner.partial-999'
    _crashed_bag(staging)
    (staging / 'params.yaml').write_text('p: 1\n')
    (staging / 'summary.json').write_text('{}')
    before = _tree(staging)
    assert main(['recover', str(staging)]) == 0
    out = tmp_path / 'runs' / 'corner.recovered'
    text = capsys.readouterr().out
    assert str(out) in text and 'params.yaml, summary.json' in text
    assert (out / 'params.yaml').read_text() == 'p: 1\n' and (out / 'summary.json').exists()
    assert (out / 'corner.recovered_0.mcap').exists() and (out / 'metadata.yaml').exists()
    assert _tree(staging) == before                       # the source is left as it was
    assert main(['recover', str(staging)]) == 2           # never over an existing result
    assert 'corner.recovered is not empty' in _one_error_line(capsys)


def test_replay_without_params_refuses(tmp_path, capsys):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'bag_0.mcap').write_bytes(b'')
    assert main(['replay', str(tmp_path / 'bag')]) == 2
    line = _one_error_line(capsys)
    assert 'has no params.yaml' in line and '--params P.yaml' in line


# --------------------------------------------------------------------------------------------
# Live runs
# --------------------------------------------------------------------------------------------

def test_rejected_run_leaves_nothing_and_reruns(tmp_path, capsys, ros_env):
    out = tmp_path / 'runs' / 'corner'
    assert main(['run', '--out', str(out), '--duration', '2', '--no-progress',
                 '--set', 'fatigue.material=UNOBTAINIUM']) == 2
    assert 'fatigue.material' in _one_error_line(capsys)
    assert not (tmp_path / 'runs').exists()               # no stub, no staging, no parent
    assert main(['run', '--out', str(out), '--duration', '2', '--no-progress']) == 0
    assert sorted(p.name for p in out.iterdir()) == ['corner_0.mcap', 'metadata.yaml',
                                                     'params.yaml', 'summary.json']
    # --overwrite of the previous run's directory works and leaves nothing beside it
    assert main(['run', '--out', str(out), '--duration', '2', '--no-progress', '--overwrite',
                 '--location', 'cg', '--json']) == 0
    assert 'location: cg' in (out / 'params.yaml').read_text()
    assert sorted(p.name for p in out.parent.iterdir()) == ['corner']


def _cli_command():
    exe = Path(sys.executable).parent / 'suspension-fatigue'
    if exe.exists():
        return [str(exe)]
    return [sys.executable, '-c', 'import sys; from suspension_fatigue.cli import main; '
            'sys.exit(main())']


@pytest.mark.subprocess
def test_sigkill_recover_replay_at_the_runs_location(tmp_path, ros_env, capsys):
    """A run killed with SIGKILL: its .partial directory holds params.yaml from before the
    first sample; recover carries it; replay analyses the run's location (not the default).
    """
    import json

    from suspension_fatigue.config import load_pipeline_params
    default = load_pipeline_params(None)['mount_force']['location']
    location = 'cg' if default != 'cg' else 'corner'
    out = tmp_path / 'runs' / 'long'
    proc = subprocess.Popen(_cli_command() + ['run', '--duration', '600', '--out', str(out),
                                              '--location', location, '--no-progress'],
                            env=dict(os.environ), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    staging = out.parent / f'long.partial-{proc.pid}'
    mcap = staging / 'long_0.mcap'
    deadline = time.monotonic() + 120
    try:
        while not (mcap.exists() and mcap.stat().st_size > 500_000):
            if time.monotonic() > deadline:
                raise TimeoutError('the run wrote no data within 120 s')
            try:
                proc.wait(timeout=0.2)              # the wait primitive: returns if it died
                raise AssertionError(f'the run ended early with code {proc.returncode}')
            except subprocess.TimeoutExpired:
                pass
        assert (staging / 'params.yaml').is_file()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not out.exists()                           # never committed
    assert main(['recover', str(staging)]) == 0
    capsys.readouterr()
    recovered = out.parent / 'long.recovered'
    assert (recovered / 'params.yaml').read_bytes() == (staging / 'params.yaml').read_bytes()
    assert main(['replay', str(recovered), '--json', '--no-progress']) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep['parameters']['mount_force']['location'] == location != default
    assert rep['summary']['samples'] > 0
