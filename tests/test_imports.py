"""The project's import graph, read with ``ast`` (nothing is imported): no import cycle among
its modules, and ``fatigue_node`` imports nothing from ``suspension_sim`` (the component's
geometry and schema live on the ground floor, :mod:`msg_tools.geometry`).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('fatigue_node', 'suspension_sim', 'msg_tools', 'suspension_fatigue')


def _modules() -> dict:
    """``{dotted module name: path}`` of every module of the project's packages."""
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob('*.py')):
            parts = path.relative_to(ROOT).with_suffix('').parts
            if parts[-1] == '__init__':
                parts = parts[:-1]
            mods['.'.join(parts)] = path
    return mods


MODULES = _modules()


def _targets(module: str, path: Path, node) -> set:
    """The project modules an ``import`` / ``from ... import`` statement names (a ``from
    package import name`` counts the submodule ``package.name`` when there is one).
    """
    names = set()
    if isinstance(node, ast.Import):
        names = {a.name for a in node.names}
    else:
        if node.level:
            base = module.split('.')
            if path.name != '__init__.py':
                base = base[:-1]
            base = base[:len(base) - (node.level - 1)]
            origin = '.'.join(base + ([node.module] if node.module else []))
        else:
            origin = node.module
        names = {origin} | {f'{origin}.{a.name}' for a in node.names}
    return {n for n in names if n in MODULES and n != module}


def _imports(module_level_only: bool) -> dict:
    """``{module: set of project modules it imports}``; function-level imports (inside a def)
    too unless ``module_level_only``.
    """
    graph = {}
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        found = set()

        def visit(node, in_function):
            for child in ast.iter_child_nodes(node):
                inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                          ast.Lambda))
                if isinstance(child, (ast.Import, ast.ImportFrom)) and \
                        not (module_level_only and in_function):
                    found.update(_targets(module, path, child))
                visit(child, inner)

        visit(tree, False)
        graph[module] = found
    return graph


def _cycles(graph: dict) -> list:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_walk_sees_the_project():
    assert {'fatigue_node.stress', 'fatigue_node.plate_fe', 'msg_tools.geometry',
            'suspension_sim.component', 'suspension_fatigue.cli'} <= set(MODULES)
    graph = _imports(module_level_only=False)
    assert 'msg_tools.geometry' in graph['fatigue_node.plate_fe']
    assert 'fatigue_node.stress' in graph['fatigue_node.stress_sources']


def test_cycle_finder_finds_a_cycle():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []


@pytest.mark.parametrize('module_level_only', [True, False],
                         ids=['module-level', 'with-function-level'])
def test_no_import_cycle(module_level_only):
    """No cycle among the project's modules: at module level (what Python executes at
    import) and also counting the imports inside functions (no circle through lazy imports,
    e.g. stress -> plate_fe -> stress).
    """
    assert _cycles(_imports(module_level_only)) == []


def test_fatigue_node_imports_nothing_from_suspension_sim():
    """Module-level and function-level imports alike."""
    graph = _imports(module_level_only=False)
    reaching = {m: sorted(t for t in targets if t.split('.')[0] == 'suspension_sim')
                for m, targets in graph.items() if m.split('.')[0] == 'fatigue_node'}
    assert {m: t for m, t in reaching.items() if t} == {}
