"""Docs stay true: the parameter tables are generated from the schemas."""
from pathlib import Path

from suspension_fatigue.docs_gen import render

REPO = Path(__file__).resolve().parents[1]


def test_parameters_doc_is_current():
    assert (REPO / 'docs' / 'parameters.md').read_text() == render(), \
        'run: python -m suspension_fatigue.docs_gen'


def test_every_doc_linked_from_readme_exists():
    import re
    readme = (REPO / 'README.md').read_text()
    for link in re.findall(r'\]\((docs/[^)]+)\)', readme):
        assert (REPO / link).exists(), link
