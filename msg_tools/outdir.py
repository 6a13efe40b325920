"""Output directories that never delete what the tool did not create (pure; no ROS imports).

Every command that writes a directory (``run``, ``demo``, ``study``, ``recover``, ``replay
--plot``, ``report``) goes through :class:`OutputDir`:

1. :meth:`OutputDir.__init__` checks the target **before anything is created** and refuses,
   with one line naming the option (:class:`msg_tools.errors.OutputDirError`), the root
   directory, the working directory or any parent of it, the home directory or any parent of
   it, a symbolic link, a file, a git repository (a directory holding ``.git``), a non-empty
   directory without ``overwrite``, and, with ``overwrite``, a directory holding anything that
   is not one of this command's outputs (the ``outputs`` layout, e.g. :data:`BAG_OUTPUTS`).
2. :meth:`OutputDir.create` makes a new, visible sibling ``<target>.partial-<pid>`` where the
   command writes everything (after a crash it is still there, for ``recover``).
3. :meth:`OutputDir.commit` moves it into place with ``rename`` (same file system). When the
   target holds a previous output, its contents are checked again, it is renamed aside to
   ``<target>.old-<pid>``, the new directory renamed in, and only then the old one deleted:
   what is deleted is exactly a directory that held only this tool's outputs.
4. :meth:`OutputDir.discard` (a clean failure, e.g. a rejected parameter) removes the staging
   directory and the parent directories :meth:`create` made, so nothing blocks a rerun.

Used as a context manager, an exception other than ``KeyboardInterrupt`` discards; an
interrupted run keeps its ``.partial-*`` directory (a closed, replayable bag prefix).
"""
from __future__ import annotations

import fnmatch
import os
import re
import shutil
from pathlib import Path
from typing import Mapping, Optional

from .errors import OutputDirError

__all__ = ['PLOT_OUTPUTS', 'BAG_OUTPUTS', 'DEMO_OUTPUTS', 'STUDY_OUTPUTS', 'PRE_RECORD_FILES',
           'OutputDir', 'check_target', 'foreign_entry', 'final_name', 'describe_outputs']

#: A layout maps a name pattern (fnmatch) to ``None`` (a regular file) or to the layout of a
#: directory of that name. Plots: PNG files only.
PLOT_OUTPUTS: Mapping[str, Optional[Mapping]] = {'*.png': None}

#: What ``run`` writes into its bag directory (and ``recover`` into a recovered one): the MCAP
#: file(s), rosbag2's metadata.yaml, the run's params.yaml and summary.json, plots/ of
#: ``run --plot``/``report``, replay_plots/ of ``replay --plot``, and the ``.orig`` copies an
#: in-place ``recover`` keeps.
BAG_OUTPUTS: Mapping[str, Optional[Mapping]] = {
    '*.mcap': None, '*.mcap.orig': None, 'metadata.yaml': None, 'metadata.yaml.orig': None,
    'params.yaml': None, 'summary.json': None, 'plots': PLOT_OUTPUTS,
    'replay_plots': PLOT_OUTPUTS}

#: What ``demo`` writes: the live run's bag, the plots, the life table and demo.json.
DEMO_OUTPUTS: Mapping[str, Optional[Mapping]] = {
    'bag_corner': BAG_OUTPUTS, 'plots': PLOT_OUTPUTS, 'life_table.md': None, 'demo.json': None}

#: What ``study`` writes: study.csv, study.json, study.md and, with --plot, PNG plots.
STUDY_OUTPUTS: Mapping[str, Optional[Mapping]] = {
    'study.csv': None, 'study.json': None, 'study.md': None, '*.png': None}

#: Files a run writes into its bag directory before the recorder opens the bag there.
PRE_RECORD_FILES = frozenset({'params.yaml'})

_STAGING_SUFFIX = re.compile(r'\.partial-\d+(?:-\d+)?$')


def final_name(name: str) -> str:
    """The directory name an output will have once committed: ``name`` without a staging
    suffix (``corner.partial-4242`` -> ``corner``); bag files are named after it.
    """
    return _STAGING_SUFFIX.sub('', name)


def describe_outputs(outputs: Mapping[str, Optional[Mapping]]) -> str:
    """``'*.mcap, metadata.yaml, ..., plots/'``: a layout in one line."""
    return ', '.join(k + ('/' if v is not None else '') for k, v in outputs.items())


def _match(name: str, outputs: Mapping[str, Optional[Mapping]]):
    for pattern, sub in outputs.items():
        if fnmatch.fnmatchcase(name, pattern):
            return True, sub
    return False, None


def foreign_entry(directory, outputs: Mapping[str, Optional[Mapping]]) -> Optional[str]:
    """The first entry of ``directory`` (relative path) that is not one of ``outputs``, or
    None when the directory holds only this tool's outputs.

    A file must be a regular file matching a file pattern, a directory a real directory
    matching a directory pattern and holding only what that pattern allows; symbolic links
    and other kinds of entries are always foreign.
    """
    directory = Path(directory)
    for entry in sorted(os.scandir(directory), key=lambda e: e.name):
        ok, sub = _match(entry.name, outputs)
        if not ok or entry.is_symlink():
            return entry.name
        if sub is None:
            if not entry.is_file(follow_symlinks=False):
                return entry.name
        else:
            if not entry.is_dir(follow_symlinks=False):
                return entry.name
            inner = foreign_entry(Path(entry.path), sub)
            if inner is not None:
                return f'{entry.name}/{inner}'
    return None


def _is_within(a: Path, b: Path) -> bool:
    """True when ``b`` is ``a`` or one of its parents (resolved paths)."""
    return a == b or b in a.parents


def check_target(target, option: str = '--out', overwrite: bool = False,
                 outputs: Mapping[str, Optional[Mapping]] = BAG_OUTPUTS,
                 overwrite_hint: str = ' (or --overwrite to replace a previous output)') -> bool:
    """Refuse an output directory the tool must not write or replace; creates nothing.

    Returns
    -------
    bool
        True when ``target`` exists and holds a previous output that :meth:`OutputDir.commit`
        will replace; False when it does not exist or is empty.

    Raises
    ------
    OutputDirError
        One line naming ``option``, the path and the reason.
    """
    target = Path(target)
    if target.is_symlink():
        raise OutputDirError(option, target, 'is a symbolic link; give the real directory')
    resolved = target.resolve()
    cwd = Path.cwd().resolve()
    home = Path.home().resolve()
    if resolved == Path(resolved.anchor):
        raise OutputDirError(option, target, 'is the root directory; choose a new directory')
    if resolved == cwd:
        raise OutputDirError(option, target, 'is the working directory; choose a new '
                             'directory (e.g. --out runs/NAME)')
    if resolved == home:
        raise OutputDirError(option, target, 'is the home directory; choose a new directory')
    if _is_within(home, resolved):
        raise OutputDirError(option, target, 'is a parent of the home directory; choose a new '
                             'directory')
    if _is_within(cwd, resolved):
        raise OutputDirError(option, target, 'is a parent of the working directory; choose a '
                             'new directory')
    if not target.exists():
        ancestor = target.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise OutputDirError(option, target, f'cannot be created: {ancestor} is not a '
                                 f'directory')
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise OutputDirError(option, target, f'cannot be created: {ancestor} is not '
                                 f'writable')
        return False
    if not target.is_dir():
        raise OutputDirError(option, target, 'exists and is not a directory')
    if (target / '.git').exists():
        raise OutputDirError(option, target, 'is a git repository (holds .git); choose a new '
                             'directory')
    try:
        empty = not any(target.iterdir())
    except OSError as exc:
        raise OutputDirError(option, target, f'cannot be read ({exc.strerror})') from None
    if empty:
        return False
    if not overwrite:
        raise OutputDirError(option, target, f'is not empty; give a new or empty directory'
                             f'{overwrite_hint}')
    foreign = foreign_entry(target, outputs)
    if foreign is not None:
        raise OutputDirError(option, target, f'holds {foreign}, which this tool did not '
                             f'write; it replaces only a directory holding its own outputs '
                             f'({describe_outputs(outputs)})')
    return True


class OutputDir:
    """A command's output directory, written in a staging sibling and committed at the end.

    Parameters
    ----------
    target : str or Path
        The directory the user asked for (``--out``).
    option : str
        The option named in errors (``--out``, ``--plot``).
    overwrite : bool
        Replace a target that holds only this tool's ``outputs`` (else a non-empty target is
        refused).
    outputs : mapping
        The command's output layout (:data:`BAG_OUTPUTS`, :data:`DEMO_OUTPUTS`, ...).
    overwrite_hint : str
        Appended to the "is not empty" refusal (how to replace on purpose).

    Examples
    --------
    >>> out = OutputDir('runs/corner', overwrite=True)          # doctest: +SKIP
    >>> with out as staging:                                     # doctest: +SKIP
    ...     (staging / 'summary.json').write_text('{}')
    ...     out.commit()
    """

    def __init__(self, target, option: str = '--out', overwrite: bool = False,
                 outputs: Mapping[str, Optional[Mapping]] = BAG_OUTPUTS,
                 overwrite_hint: str = ' (or --overwrite to replace a previous output)'):
        self.target = Path(target)
        self.option = option
        self.overwrite = overwrite
        self.outputs = outputs
        self.replaces = check_target(self.target, option, overwrite, outputs, overwrite_hint)
        self.staging: Optional[Path] = None
        self._made_parents: list = []
        self.committed = False

    def create(self) -> Path:
        """Make the staging directory ``<target>.partial-<pid>`` (and missing parents)."""
        parent = self.target.parent
        missing = []
        p = parent
        while not p.exists():
            missing.append(p)
            p = p.parent
        parent.mkdir(parents=True, exist_ok=True)
        self._made_parents = missing                      # innermost first
        base = f'{self.target.name}.partial-{os.getpid()}'
        for n in range(1000):
            candidate = parent / (base if n == 0 else f'{base}-{n}')
            try:
                candidate.mkdir()
            except FileExistsError:
                continue                                  # left by an earlier process
            self.staging = candidate
            return candidate
        raise OutputDirError(self.option, self.target, f'no free staging name {base}-N')

    def commit(self) -> Path:
        """Move the staging directory into place; return the target."""
        if self.staging is None or self.committed:
            raise RuntimeError('OutputDir.commit without a staging directory')
        target = self.target
        if target.exists() and not target.is_symlink() and target.is_dir() and \
                any(target.iterdir()):
            # Checked again: the target may have changed while the command ran.
            try:
                check_target(target, self.option, self.overwrite, self.outputs)
            except OutputDirError as exc:
                raise OutputDirError(self.option, target,
                                     f'changed during the run ({exc.reason}); the new outputs '
                                     f'are in {self.staging}') from None
            old = target.parent / f'{target.name}.old-{os.getpid()}'
            os.rename(target, old)
            try:
                os.rename(self.staging, target)
            except OSError:
                os.rename(old, target)
                raise
            shutil.rmtree(old)                            # held only this tool's outputs
        else:
            try:
                os.replace(self.staging, target)          # new, or an empty directory
            except OSError as exc:
                raise OutputDirError(self.option, target,
                                     f'could not be created ({exc.strerror}); the outputs are '
                                     f'in {self.staging}') from None
        self.committed = True
        return target

    def discard(self) -> None:
        """Remove the staging directory and the parents :meth:`create` made (if empty)."""
        if self.staging is not None and not self.committed and self.staging.exists():
            shutil.rmtree(self.staging)                   # created by this object
        self.staging = None
        for p in self._made_parents:
            try:
                p.rmdir()
            except OSError:
                break                                     # not empty: someone uses it
        self._made_parents = []

    def __enter__(self) -> Path:
        return self.create()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and not self.committed and \
                not issubclass(exc_type, KeyboardInterrupt):
            self.discard()
