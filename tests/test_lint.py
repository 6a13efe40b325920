"""Lint with ament's own linters, as the ament_python package template's tests do.

``ament_flake8`` with ament's configuration (line length 99, the ROS 2 default) and
``ament_pep257`` with the numpydoc convention: the project's docstrings follow numpydoc (summary
on the first line), which ament's own convention (summary on the second line, D213) contradicts.
The codes left out, and why, are in docs/architecture.md (Tests). Both run in this process on the
project's packages, its tests, the bench scripts and setup.py.
"""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = [str(ROOT / p) for p in ('fatigue_node', 'msg_tools', 'suspension_fatigue',
                                 'suspension_sim', 'tests', 'bench', 'setup.py')]
LINE_LENGTH = 99
#: Missing docstrings (D100-D106: ament ignores them too), a summary that wraps onto a second
#: line (D205, D400) and the imperative mood (D401): see docs/architecture.md (Tests).
PEP257_IGNORE = ['D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D205', 'D400', 'D401']


@pytest.mark.linter
def test_flake8():
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=['--linelength', str(LINE_LENGTH)] + PATHS)
    assert rc == 0, f'{len(errors)} flake8 findings:\n' + '\n'.join(errors)


@pytest.mark.linter
def test_pep257():
    from ament_pep257.main import main
    rc = main(argv=PATHS + ['--convention', 'numpy', '--add-ignore'] + PEP257_IGNORE)
    assert rc == 0, 'pep257 findings (printed above)'
