"""One source for each fact (issue 15, item 6).

* The params files exist once: the packaged file in ``suspension_fatigue/data/``; any other
  file of that name in the repository is a link to it or the same bytes.
* The node executables are listed once (setup.py's ``NODES``); the installed entry points, the
  graph runner and the README agree with it.
* Parameter defaults live in the schemas; the few code defaults that repeat a schema default
  (library keyword defaults) equal it.
* The docs do not point outside the repository (the toolchain notes are docs/ros2_toolchain.md).
"""
from __future__ import annotations

import ast
import dataclasses
import importlib
import importlib.metadata
import inspect
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / 'suspension_fatigue' / 'data'
#: Directories that are not the project's sources (venv, build and colcon outputs, caches).
NOT_SOURCES = {'.venv', '.git', 'build', 'install', 'log', 'runs', '.pytest_cache',
               '__pycache__', '.hypothesis'}


def _repo_files(name):
    """Every file (or link) called ``name`` in the repository's own directories."""
    out = []
    stack = [REPO]
    while stack:
        d = stack.pop()
        for p in d.iterdir():
            if p.name in NOT_SOURCES or p.name.endswith('.egg-info'):
                continue
            if p.is_dir() and not p.is_symlink():
                stack.append(p)
            elif p.name == name:
                out.append(p)
    return out


def _literal(path: Path, name: str):
    """The literal value assigned to module-level ``name`` in ``path`` (read, not imported)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', None) == name:
            return ast.literal_eval(node.value)
    raise AssertionError(f'{path.relative_to(REPO)} assigns no literal {name}')


# -- params files ---------------------------------------------------------------------------

PARAMS_FILES = ('thesis_vehicle.yaml', 'light_truck_battery_box.yaml')


def test_the_packaged_params_files_are_the_files():
    for name in PARAMS_FILES:
        packaged = DATA / name
        assert packaged.is_file() and not packaged.is_symlink(), \
            f'{packaged.relative_to(REPO)} must be the file itself (the one copy)'
    from suspension_fatigue.config import default_params_path
    assert default_params_path().resolve() == (DATA / 'thesis_vehicle.yaml').resolve()


@pytest.mark.parametrize('name', PARAMS_FILES)
def test_every_other_params_file_is_the_packaged_one(name):
    packaged = DATA / name
    others = [p for p in _repo_files(name) if p != packaged]
    assert (REPO / 'config' / name) in others, 'config/ keeps the file for --params-file users'
    for p in others:
        where = p.relative_to(REPO)
        if p.is_symlink():
            assert p.resolve() == packaged.resolve(), f'{where} links elsewhere'
        else:
            assert p.read_bytes() == packaged.read_bytes(), \
                f'{where} differs from {packaged.relative_to(REPO)} (make it a link to it)'


def test_setup_installs_config_and_packages_data():
    setup = (REPO / 'setup.py').read_text()
    assert "glob('config/*')" in setup
    assert "'suspension_fatigue': ['data/*']" in setup


# -- node executables -----------------------------------------------------------------------

def test_installed_entry_points_are_setup_py_nodes():
    """The one list is setup.py's NODES; the installed metadata is built from it (a stale
    install, e.g. after adding a node without reinstalling, fails here).
    """
    from suspension_fatigue.executables import node_entry_points
    assert node_entry_points() == dict(sorted(_literal(REPO / 'setup.py', 'NODES').items()))


def test_node_entry_points_import():
    from suspension_fatigue.executables import node_entry_points
    for exe, target in node_entry_points().items():
        module, _, func = target.partition(':')
        assert callable(getattr(importlib.import_module(module), func)), exe


def test_graph_nodes_are_node_executables():
    """The live graph's nodes (one tuple, ``msg_tools.nodes.flow.PIPELINE_NODES``, which the
    graph runner uses) are node executables, and the source's default ``wait_for`` is the rest
    of them.
    """
    from suspension_fatigue.executables import node_entry_points
    from suspension_sim.road import ROAD_PROFILE_SCHEMA
    graph = _literal(REPO / 'msg_tools' / 'nodes' / 'flow.py', 'PIPELINE_NODES')
    assert set(graph) <= set(node_entry_points())
    assert set(node_entry_points()) - set(graph) == {'replay', 'imu_motion', 'scene_markers'}
    assert ROAD_PROFILE_SCHEMA['wait_for'].default == graph[1:]
    assert 'PIPELINE_NODES' in (REPO / 'suspension_fatigue' / 'nodes' / 'graph.py').read_text()


def test_graph_runner_keeps_no_copy_of_the_executables():
    """No string in graph.py names a node's entry-point module (the one-process runner
    imports the node classes; that is code, not a list).
    """
    tree = ast.parse((REPO / 'suspension_fatigue' / 'nodes' / 'graph.py').read_text())
    strings = {n.value for n in ast.walk(tree)
               if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    for target in _literal(REPO / 'setup.py', 'NODES').values():
        assert not {target, target.split(':')[0]} & strings, target


def test_readme_names_the_node_executables():
    readme = (REPO / 'README.md').read_text()
    m = re.search(r'`<node>` one of ((?:`\w+`,?\s*)+)', readme)
    assert m, 'README.md: the `<node>` one of ... sentence'
    from suspension_fatigue.executables import node_entry_points
    assert set(re.findall(r'`(\w+)`', m.group(1))) == set(node_entry_points())


def test_not_installed_is_one_clear_error(monkeypatch):
    from suspension_fatigue import executables

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)
    monkeypatch.setattr(executables.importlib.metadata, 'distribution', missing)
    with pytest.raises(executables.NotInstalledError) as e:
        executables.node_entry_points()
    msg = str(e.value)
    assert '\n' not in msg and 'not installed' in msg and 'pip install -e .' in msg


@pytest.mark.dds
def test_node_command_comes_from_the_entry_points(tmp_path, monkeypatch):
    """Console script next to the interpreter when present, else ``module:function`` of the
    entry point through this interpreter; an unknown executable is a GraphError.
    """
    import sys

    from suspension_fatigue.executables import node_entry_points
    from suspension_fatigue.nodes import graph
    eps = node_entry_points()
    fake_python = tmp_path / 'python'          # a directory without console scripts
    monkeypatch.setattr(sys, 'executable', str(fake_python))
    cmd = graph._node_command('fatigue')
    module, _, func = eps['fatigue'].partition(':')
    assert cmd[:2] == [str(fake_python), '-c']
    assert f'from {module} import {func}' in cmd[2]
    (tmp_path / 'fatigue').write_text('')
    assert graph._node_command('fatigue') == [str(tmp_path / 'fatigue')]
    with pytest.raises(graph.GraphError, match='not an entry point'):
        graph._node_command('no_such_node')


# -- defaults only in the schemas -------------------------------------------------------------

def _schemas():
    from fatigue_node.pipeline import FATIGUE_SCHEMA
    from msg_tools.geometry import MOUNT_FORCE_SCHEMA
    return FATIGUE_SCHEMA, MOUNT_FORCE_SCHEMA


def test_stress_keeps_no_copy_of_the_schema_defaults():
    import fatigue_node.stress as stress
    import fatigue_node.stress_sources as sources
    for name in ('FATIGUE_STRESS_DEFAULTS', 'MOUNT_DEFAULTS'):
        assert not hasattr(stress, name) and not hasattr(sources, name), name
    # no module-level dict of parameter names and values left in the stress modules
    fatigue, mounts = _schemas()
    keys = set(fatigue.names()) | set(mounts.names())
    for mod in (stress, sources):
        for name, value in vars(mod).items():
            if isinstance(value, dict):
                assert not (set(value) & keys), f'{mod.__name__}.{name} repeats schema keys'


def _defaults(func):
    return {k: p.default for k, p in inspect.signature(func).parameters.items()
            if p.default is not inspect.Parameter.empty}


def test_code_defaults_that_repeat_a_schema_default_equal_it():
    """Library keyword defaults (a plate FE or S-N curve used without a params file) are the
    schema's values; this test is their link to the one source.
    """
    from fatigue_node import margins, miner, plate_fe, sn
    from suspension_sim import component
    from suspension_sim.vehicle import VEHICLE_SIM_SCHEMA
    fatigue, mounts = _schemas()
    F, M = fatigue.defaults(), mounts.defaults()
    checks = []
    d = _defaults(plate_fe.plate_stress_model)
    checks += [(d['footprint'], M['component_footprint']),
               (d['thickness'], M['component_thickness']),
               (d['mount_positions'], M['mount_positions']),
               (tuple(d['mount_names']), M['mount_names']),
               (d['youngs_modulus'], F['plate_youngs_modulus']),
               (d['poisson'], F['plate_poisson']),
               (d['density'], M['component_density']),
               (d['mesh_size'], F['plate_mesh_size']),
               (d['extra_probes'], F['extra_probes']),
               (d['kt'], F['stress_concentration']),
               (d['mount_inset'], M['mount_inset']),
               (d['bolt_diameter'], M['bolt_diameter']),
               (d['bolt_head_diameter'], M['bolt_head_diameter'])]
    d = _defaults(plate_fe.PlateModel.__init__)
    checks += [(d['youngs_modulus'], F['plate_youngs_modulus']),
               (d['poisson'], F['plate_poisson']), (d['density'], M['component_density'])]
    fields = {f.name: f.default for f in dataclasses.fields(component.ComponentParams)}
    checks += [(tuple(fields['footprint']), M['component_footprint']),
               (fields['thickness'], M['component_thickness']),
               (fields['density'], M['component_density']),
               (fields['bolt_diameter'], M['bolt_diameter']),
               (fields['bolt_head_diameter'], M['bolt_head_diameter'])]
    fields = {f.name: f.default for f in dataclasses.fields(sn.SNCurve)}
    checks += [(fields['mean_stress'], F['mean_stress']), (fields['extension'], F['sn_extension']),
               (fields['knee_cycles'], F['knee_cycles']),
               (fields['compressive_mean_benefit'], F['compressive_mean_benefit'])]
    checks += [(_defaults(miner.MinerDamage.__init__)['matrix_bin_width'], F['matrix_bin_width']),
               (margins.DEFAULT_N_REF, F['n_ref'])]
    cx = VEHICLE_SIM_SCHEMA['corner_x'].default
    checks += [(component.DEFAULT_FRONT_AXLE_X, (cx[0] + cx[1]) / 2)]
    bad = [(i, code, schema) for i, (code, schema) in enumerate(checks) if code != schema]
    assert not bad, bad


# -- docs inside the repository ---------------------------------------------------------------

def _doc_files():
    return [REPO / 'README.md'] + sorted((REPO / 'docs').glob('*.md'))


def test_docs_do_not_point_outside_the_repository():
    offenders = []
    for path in _doc_files():
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if '../shared' in line or re.search(r'(?<![\w/])shared/', line):
                offenders.append(f'{path.relative_to(REPO)}:{n}: {line.strip()}')
            for target in re.findall(r'\]\(([^)#\s]+)', line):
                if re.match(r'[a-z]+:', target):          # http:, https:, mailto:
                    continue
                resolved = (path.parent / target).resolve()
                if REPO not in resolved.parents and resolved != REPO:
                    offenders.append(f'{path.relative_to(REPO)}:{n}: {target} is outside')
                elif not resolved.exists():
                    offenders.append(f'{path.relative_to(REPO)}:{n}: {target} does not exist')
    assert not offenders, '\n'.join(offenders)


def test_sources_cite_the_toolchain_notes_inside_the_repository():
    offenders = []
    for pkg in ('suspension_sim', 'fatigue_node', 'msg_tools', 'suspension_fatigue', 'tests',
                'bench'):
        for path in (REPO / pkg).rglob('*.py'):
            if path == Path(__file__).resolve():
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if '../shared' in line:
                    offenders.append(f'{path.relative_to(REPO)}:{n}')
    assert not offenders, offenders
    assert (REPO / 'docs' / 'ros2_toolchain.md').is_file()
    readme = (REPO / 'README.md').read_text()
    assert '(docs/ros2_toolchain.md)' in readme, 'README.md links the toolchain notes'
