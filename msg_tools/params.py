"""Parameters as validated data (pure; no rclpy).

Each node declares its parameters once, as a :class:`ParamSchema` of :class:`Param` entries
(name, default, unit, range, choices, description). The same schema

* declares the ROS 2 parameters with descriptors and ranges (``msg_tools.nodes.ros_params``),
* validates a params file for the CLI and offline replay (:meth:`ParamSchema.validate`),
* documents the parameters (:meth:`ParamSchema.markdown`).

A params file is a ROS 2 params YAML: ``<node_name>: ros__parameters: {key: value}``.
Unknown keys, wrong types, wrong array lengths and out-of-range values are rejected with a
:class:`~msg_tools.errors.ParameterError` naming ``node.key``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Tuple

import yaml

from .errors import InputFileError, ParameterError

__all__ = ['Param', 'ParamSchema', 'load_params_file', 'apply_overrides', 'parse_override',
           'node_section', 'read_yaml_file', 'section_from_file']


@dataclass(frozen=True)
class Param:
    """One parameter.

    Parameters
    ----------
    name : str
        Key in the params file (snake_case, SI unit in ``unit``).
    default : bool, int, float, str, or tuple of float/int/str
        Default value; its type is the parameter's type (a tuple means an array).
    description : str
        One line for docs and the ROS 2 descriptor.
    unit : str
        SI unit (``'kg'``, ``'N/m'``, ``'m'``), empty when dimensionless.
    min, max : float, optional
        Inclusive range of a number or of every array element.
    min_exclusive : bool
        If true, ``min`` itself is not allowed (``> 0`` rather than ``>= 0``).
    choices : tuple of str, optional
        Allowed values of a string parameter (or of every element of a string array).
    length : int or tuple of int, optional
        Allowed array length(s); ``None`` allows any length (including empty when allowed).
    element : type, optional
        Element type of an array whose default is empty (``float``, ``int`` or ``str``).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    min: Optional[float] = None
    max: Optional[float] = None
    min_exclusive: bool = False
    choices: Optional[Tuple[str, ...]] = None
    length: Any = None
    element: Optional[type] = None

    @property
    def is_array(self) -> bool:
        return isinstance(self.default, (tuple, list))

    @property
    def kind(self) -> type:
        """bool, int, float or str (the element type for arrays)."""
        if self.is_array:
            if self.element is not None:
                return self.element
            return type(self.default[0]) if self.default else float
        return type(self.default)

    def expected(self) -> str:
        kind = {bool: 'a boolean', int: 'an integer', float: 'a number', str: 'a string'}[
            self.kind]
        if self.is_array:
            n = self.length
            count = ('any number of' if n is None else
                     ' or '.join(str(v) for v in (n if isinstance(n, tuple) else (n,))))
            kind = f'an array of {count} ' + kind.split(' ', 1)[1] + 's'
        parts = [kind]
        if self.choices:
            parts.append('one of ' + ', '.join(self.choices))
        if self.min is not None:
            parts.append(('> ' if self.min_exclusive else '>= ') + f'{self.min:g}')
        if self.max is not None:
            parts.append(f'<= {self.max:g}')
        if self.unit:
            parts.append(f'in {self.unit}')
        return ' '.join(parts)

    def _check_scalar(self, qualname: str, value, whole) -> Any:
        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(qualname, self.expected(), whole)
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(qualname, self.expected(), whole)
            if self.choices and value not in self.choices:
                raise ParameterError(qualname, self.expected(), whole)
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(qualname, self.expected(), whole)
        if kind is int:
            if isinstance(value, float):
                if not value.is_integer():
                    raise ParameterError(qualname, self.expected(), whole)
                value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(qualname, self.expected(), whole)
        if self.min is not None and (value < self.min or (self.min_exclusive and
                                                          value == self.min)):
            raise ParameterError(qualname, self.expected(), whole)
        if self.max is not None and value > self.max:
            raise ParameterError(qualname, self.expected(), whole)
        return value

    def check(self, qualname: str, value) -> Any:
        """Return the value converted to the parameter's type, or raise ParameterError."""
        if self.is_array:
            if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
                raise ParameterError(qualname, self.expected(), value)
            values = list(value)
            if self.length is not None:
                allowed = self.length if isinstance(self.length, tuple) else (self.length,)
                if len(values) not in allowed:
                    raise ParameterError(qualname, self.expected(), values)
            return tuple(self._check_scalar(qualname, v, values) for v in values)
        return self._check_scalar(qualname, value, value)


@dataclass(frozen=True)
class ParamSchema:
    """The parameters of one node (``node_name`` is the params-file section)."""

    node_name: str
    params: Tuple[Param, ...]

    def __post_init__(self):
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f'duplicate parameter names in schema {self.node_name}')

    def __getitem__(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    def names(self) -> Tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def defaults(self) -> Dict[str, Any]:
        return {p.name: p.default for p in self.params}

    def validate(self, values: Optional[Mapping[str, Any]] = None,
                 ignore: Iterable[str] = ('use_sim_time',),
                 shared: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
        """Defaults overlaid by ``shared`` then ``values``, each checked.

        Unknown keys in ``values`` (the node's own section) are an error; keys of ``shared``
        (the params file's ``/**`` section, e.g. ``dt``) that this schema does not declare
        are ignored, since they belong to other nodes.
        """
        merged = {k: v for k, v in (shared or {}).items() if k in self.names()}
        merged.update(values or {})
        values = merged
        ignore = set(ignore)
        known = set(self.names())
        for key in values:
            if key not in known and key not in ignore:
                raise ParameterError(f'{self.node_name}.{key}',
                                     'one of the known keys: ' + ', '.join(sorted(known)),
                                     'an unknown key')
        out = {}
        for p in self.params:
            out[p.name] = p.check(f'{self.node_name}.{p.name}', values.get(p.name, p.default))
        return out

    def markdown(self) -> str:
        """A Markdown table of the parameters (for docs)."""
        rows = ['| parameter | default | unit | allowed | description |',
                '|---|---|---|---|---|']
        for p in self.params:
            default = list(p.default) if p.is_array else p.default
            rows.append(f'| `{p.name}` | `{default}` | {p.unit} | {p.expected()} | '
                        f'{p.description} |')
        return '\n'.join(rows)


#: libyaml's safe loader when PyYAML was built with it (same resolver and constructors as
#: ``yaml.safe_load``, so the same values; the parsing runs in C, ~10x faster).
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def read_yaml_file(path, kind: str):
    """Parse a YAML file; a missing, unreadable, binary (not UTF-8 text) or invalid file is an
    InputFileError that names the path and the ``kind`` of file (``'params'``, ``'material'``,
    ``'mounts'``).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(path, f'no such {kind} file') from None
    except IsADirectoryError:
        raise InputFileError(path, f'is a directory, expected a {kind} YAML file') from None
    except OSError as exc:
        raise InputFileError(path, f'cannot read {kind} file ({exc.strerror})') from None
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise InputFileError(path, f'not a text file (byte {exc.start} is not UTF-8); '
                                   f'expected a {kind} YAML file') from None
    if '\x00' in text:
        raise InputFileError(path, f'not a text file (NUL byte at {text.index(chr(0))}); '
                                   f'expected a {kind} YAML file')
    try:
        return yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise InputFileError(path, f'not valid YAML{where}: {problem}; expected a {kind} '
                                   'YAML file') from None


def load_params_file(path) -> Dict[str, Dict[str, Any]]:
    """Read a ROS 2 params YAML into ``{node_name: {key: value}}``.

    Accepts ``node: {ros__parameters: {...}}`` and the wildcard section ``/**``. An empty file,
    a document that is not a mapping (a list, a scalar) or a section without
    ``ros__parameters`` is an :class:`~msg_tools.errors.InputFileError`.
    """
    path = Path(path)
    doc = read_yaml_file(path, 'params')
    if doc is None:
        raise InputFileError(path, 'the params file is empty; expected a mapping of node '
                                   'names to ros__parameters (NODE: {ros__parameters: {...}})')
    if not isinstance(doc, dict):
        raise InputFileError(path, 'expected a mapping of node names to ros__parameters, '
                                   f'got a YAML {type(doc).__name__}')
    out: Dict[str, Dict[str, Any]] = {}
    for node, section in doc.items():
        name = str(node).lstrip('/')
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise InputFileError(path, f'section {node!r}: expected a ros__parameters mapping')
        params = section['ros__parameters'] or {}
        if not isinstance(params, dict):
            raise InputFileError(path, f'{node}.ros__parameters: expected a mapping')
        out.setdefault(name, {}).update(params)
    return out


def section_from_file(path, schema: 'ParamSchema') -> Dict[str, Any]:
    """The validated section ``schema.node_name`` of the params file ``path`` (a node that
    shares another node's section, e.g. the fatigue node the component geometry).
    """
    return schema.validate(node_section(load_params_file(path), schema.node_name))


def node_section(tree: Mapping[str, Mapping[str, Any]], node_name: str) -> Dict[str, Any]:
    """The parameters for ``node_name``: the ``**`` wildcard section overlaid by its own."""
    merged = dict(tree.get('**', {}))
    merged.update(tree.get(node_name, {}))
    return merged


def parse_override(text: str) -> Tuple[str, str, Any]:
    """Parse ``node.param=value`` (value as a YAML scalar or flow list)."""
    if '=' not in text or '.' not in text.split('=', 1)[0]:
        raise ParameterError('--set', 'node.param=value', text)
    key, raw = text.split('=', 1)
    node, param = key.split('.', 1)
    if not node or not param:
        raise ParameterError('--set', 'node.param=value', text)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ParameterError('--set', 'a YAML value after =', text) from None
    return node, param, value


def apply_overrides(tree: Mapping[str, Mapping[str, Any]],
                    overrides: Sequence[str]) -> Dict[str, Dict[str, Any]]:
    """A copy of ``tree`` with each ``node.param=value`` override applied."""
    out = {k: dict(v) for k, v in tree.items()}
    for text in overrides or ():
        node, param, value = parse_override(text)
        out.setdefault(node, {})[param] = value
    return out
