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
    # an earlier demo's output (only what demo writes) is replaced; see test_outdir.py for
    # directories holding anything else (refused, never deleted)
    (out / 'plots').mkdir(parents=True)
    (out / 'plots' / 'old.png').write_bytes(b'png')
    (out / 'demo.json').write_text('{}')
    assert cli.main(['demo', '--out', str(out), '--duration', '2', '--no-progress']) == 0
    assert not (out / 'plots' / 'old.png').exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != 'ros_log') == ['demo']
    text = capsys.readouterr().out
    assert '| corner |' in text and '| center |' in text
    assert 'reproduced exactly by offline replay: True' in text
    assert (out / 'plots' / 'life_per_location.png').exists()
    assert (out / 'bag_corner' / 'metadata.yaml').exists()


def test_user_error_is_one_line(capsys):
    assert cli.main(['run', '--duration', '-1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('suspension-fatigue run: error: parameter')


def test_text_summary_without_none_and_readable_numbers():
    from suspension_fatigue.commands.run import fmt_life, format_summary
    inf = float('inf')
    text = format_summary({'duration_s': 2.0, 'samples': 2000, 'gaps': {'count': 0},
                           'material': 'AISI1040', 'mean_stress': None, 'residue': 'half',
                           'worst_probe': None, 'damage': 0.0, 'min_life_hours': inf,
                           'min_life_repetitions': inf, 'min_life_km': None,
                           'probes': {'p': {'damage': 0.0, 'life_hours': inf}}}, 'run:')
    assert 'None' not in text and 'inf ' not in text and 'nan' not in text
    assert 'no damage (infinite' in text
    assert fmt_life(1.5e38, 'h') == '1.5e+38 h' and fmt_life(None, 'h') == 'n/a'
    # the answer to act on: verdict, margin, and the flags that did not hold
    text = format_summary({'duration_s': 2.0, 'samples': 2000, 'gaps': {'count': 0},
                           'worst_probe': 'p', 'damage': 1e-40, 'min_life_hours': 1.5e38,
                           'verdict': 'extrapolated: read it as no fatigue damage',
                           'equivalent_amplitude_mpa': 0.69, 'n_ref': 1e6,
                           'max_amplitude_mpa': 1.82, 'knee_amplitude_mpa': 382.0,
                           'margin': 209.7,
                           'validity': {'sn_extrapolation': {'ok': False, 'advice': 'quote it'},
                                        'mount_deflection': {'ok': True, 'advice': 'fine'}},
                           'probes': {}}, 'run:')
    assert 'verdict: extrapolated: read it as no fatigue damage' in text
    assert 'S_eq 0.69 MPa at 1e+06 cycles' in text and 'margin 209.7' in text
    assert 'WARN sn_extrapolation: quote it' in text and 'fine' not in text
    from suspension_fatigue.commands.run import fmt_number
    assert fmt_number(16000) == '16000' and fmt_number(0.5, 's') == '0.5 s'
