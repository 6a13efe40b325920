"""The `suspension-fatigue` dispatcher: help, one-line errors, every subcommand loads."""
import importlib
import pkgutil

import pytest

from suspension_fatigue import cli, commands


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(['--help'])
    assert e.value.code == 0
    assert 'demo' in capsys.readouterr().out


def test_every_subcommand_module_imports():
    for info in pkgutil.iter_modules(commands.__path__):
        if info.name.startswith('_'):
            continue                     # helpers shared by subcommands
        mod = importlib.import_module(f'{commands.__name__}.{info.name}')
        assert isinstance(mod.NAME, str) and mod.HELP and callable(mod.run), info.name


def test_no_subcommand_prints_help_and_fails(capsys):
    assert cli.main([]) == 2
    assert 'usage' in capsys.readouterr().err


def test_demo_runs(capsys, tmp_path, ros_env):
    out = tmp_path / 'demo'
    assert cli.main(['demo', '--out', str(out), '--duration', '2', '--no-progress']) == 0
    text = capsys.readouterr().out
    assert '| corner |' in text and '| center |' in text
    assert 'reproduced exactly by offline replay: True' in text
    assert (out / 'plots' / 'life_per_location.png').exists()
    assert (out / 'bag_corner' / 'metadata.yaml').exists()


def test_user_error_is_one_line(capsys):
    assert cli.main(['run', '--duration', '-1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('suspension-fatigue run: error: parameter')
