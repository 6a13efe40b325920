"""Parameters as validated data: schema checks, params files, overrides."""
import pytest

from msg_tools.errors import InputFileError, ParameterError
from msg_tools.params import (Param, ParamSchema, apply_overrides, load_params_file,
                              node_section, parse_override)

SCHEMA = ParamSchema('demo_node', (
    Param('mass', 1.0, 'a mass', unit='kg', min=0.0, min_exclusive=True),
    Param('count', 3, 'a count', min=1, max=10),
    Param('model', 'a', 'a model', choices=('a', 'b')),
    Param('corners', (1.0, 2.0, 3.0, 4.0), 'per corner', unit='m', length=4),
    Param('names', ('x',), 'names'),
    Param('flag', False, 'a flag'),
))


def test_defaults_and_conversion():
    v = SCHEMA.validate({'mass': 2, 'corners': [1, 2, 3, 4]})
    assert v['mass'] == 2.0 and isinstance(v['mass'], float)
    assert v['corners'] == (1.0, 2.0, 3.0, 4.0)
    assert v['count'] == 3 and v['flag'] is False


@pytest.mark.parametrize('values, match', [
    ({'mass': 0.0}, r'demo_node\.mass: expected a number > 0 in kg, got 0\.0'),
    ({'mass': -1}, r'demo_node\.mass'),
    ({'mass': float('nan')}, r'demo_node\.mass'),
    ({'mass': 'heavy'}, r'demo_node\.mass: expected a number'),
    ({'mass': True}, r'demo_node\.mass'),
    ({'count': 11}, r'demo_node\.count: expected an integer >= 1 <= 10'),
    ({'count': 2.5}, r'demo_node\.count'),
    ({'model': 'c'}, r'demo_node\.model: expected a string one of a, b'),
    ({'corners': [1.0, 2.0]}, r'demo_node\.corners: expected an array of 4 numbers'),
    ({'corners': 1.0}, r'demo_node\.corners'),
    ({'flag': 1}, r'demo_node\.flag: expected a boolean'),
    ({'bogus': 1}, r'demo_node\.bogus: expected one of the known keys'),
])
def test_invalid_values_name_the_key(values, match):
    with pytest.raises(ParameterError, match=match):
        SCHEMA.validate(values)


def test_params_file_and_overrides(tmp_path):
    p = tmp_path / 'p.yaml'
    p.write_text('demo_node:\n  ros__parameters:\n    mass: 5.0\n'
                 '/**:\n  ros__parameters:\n    count: 4\n')
    tree = load_params_file(p)
    assert node_section(tree, 'demo_node') == {'mass': 5.0, 'count': 4}
    tree = apply_overrides(tree, ['demo_node.mass=7', 'demo_node.corners=[1,1,1,1]'])
    assert SCHEMA.validate(node_section(tree, 'demo_node'))['mass'] == 7.0
    assert parse_override('a.b=[1, 2]') == ('a', 'b', [1, 2])


@pytest.mark.parametrize('text', ['mass=1', 'a.=1', '.b=1', 'nodot'])
def test_bad_override(text):
    with pytest.raises(ParameterError, match='--set'):
        parse_override(text)


def test_bad_params_files(tmp_path):
    with pytest.raises(InputFileError, match='no such params file'):
        load_params_file(tmp_path / 'missing.yaml')
    p = tmp_path / 'bad.yaml'
    p.write_text('demo_node:\n  mass: 1\n')
    with pytest.raises(InputFileError, match='ros__parameters'):
        load_params_file(p)
    p.write_text('a: [unclosed\n')
    with pytest.raises(InputFileError, match='not valid YAML'):
        load_params_file(p)


def test_markdown_table():
    md = SCHEMA.markdown()
    assert '| `mass` | `1.0` | kg |' in md
