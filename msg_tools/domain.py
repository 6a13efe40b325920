"""A private DDS domain per run: one that no one else on this host uses (pure; no rclpy).

Why: DDS graphs on one domain see each other. Two runs of the node graph on the default domain
0 consume each other's blocks (docs/architecture.md, "Isolation"). So every run takes a domain
of its own from :data:`DOMAIN_RANGE` unless the user names one on purpose (``--domain-id``,
``ROS_DOMAIN_ID``).

A domain is free when both hold:

1. no other run of this tool holds it: each run keeps an exclusive ``fcntl.flock`` on
   ``<lock dir>/domain-<N>.lock`` for its whole lifetime (the kernel releases it when the
   process dies, even by SIGKILL, so no stale lock survives a crash);
2. no other DDS participant lives on it: Fast DDS (and every RTPS implementation with the
   default port mapping) binds, per participant, the UDP ports
   ``7400 + 250 * domain + 10 + 2 * participant_id`` (discovery unicast) and ``... + 11 + 2 *
   participant_id`` (user unicast), and ``7400 + 250 * domain`` (discovery multicast, when
   multicast discovery is on). A port we cannot bind means a live participant (measured on
   this machine with ``ss -ulnp``: every participant binds its unicast ports on 0.0.0.0, the
   multicast port only without ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).

The lock directory is per host: ``$SUSPENSION_FATIGUE_DOMAIN_DIR`` or
``<tempdir>/suspension_fatigue-domains`` (created world-writable with the sticky bit, like
``/tmp``, so that every user's runs share one allocator; lock files are opened read-only,
which is enough for ``flock``, and never deleted).
"""
from __future__ import annotations

import errno
import fcntl
import os
import socket
import stat
import tempfile
from pathlib import Path
from typing import Iterable, Mapping, Optional, Tuple

from msg_tools.errors import ParameterError, SuspensionFatigueError

__all__ = ['DOMAIN_RANGE', 'MAX_DOMAIN_ID', 'DomainLease', 'DomainError', 'allocate_domain',
           'default_lock_dir', 'domain_ports', 'domain_ports_in_use', 'resolve_domain',
           'validate_domain_id']

#: Domains handed out to runs (inclusive). ROS 2 accepts 0..232 with the default port
#: mapping (``docs/ros2_toolchain.md``); 0..99 are left to users and their own graphs.
DOMAIN_RANGE: Tuple[int, int] = (100, 232)
#: The largest valid ROS_DOMAIN_ID (Fast DDS port arithmetic stays below 65536).
MAX_DOMAIN_ID = 232
#: RTPS port mapping (RTPS 2.x spec 9.6.1.1, Fast DDS defaults).
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN = 7400, 250, 2
OFFSET_DISCOVERY_MULTICAST, OFFSET_DISCOVERY_UNICAST, OFFSET_USER_UNICAST = 0, 10, 11
#: Participant ids probed per domain (a multi-process graph has 6 participants; the first
#: ones can have exited while later ones still live).
PROBED_PARTICIPANTS = 8
LOCK_DIR_ENV = 'SUSPENSION_FATIGUE_DOMAIN_DIR'


class DomainError(SuspensionFatigueError, RuntimeError):
    """No free DDS domain could be found (every one locked or in use)."""


def validate_domain_id(value, name: str = '--domain-id') -> int:
    """``value`` as a domain id 0..232, else a :class:`ParameterError` naming ``name``."""
    try:
        ok = not isinstance(value, bool) and int(value) == float(value)
    except (TypeError, ValueError):
        ok = False
    if not ok or not 0 <= int(value) <= MAX_DOMAIN_ID:
        raise ParameterError(name, f'an integer DDS domain id 0..{MAX_DOMAIN_ID}', value)
    return int(value)


def domain_ports(domain_id: int, participants: int = PROBED_PARTICIPANTS) -> Tuple[int, ...]:
    """The UDP ports a live participant of ``domain_id`` binds (multicast discovery port, then
    the discovery and user unicast ports of participant ids ``0..participants-1``).
    """
    base = PORT_BASE + DOMAIN_GAIN * validate_domain_id(domain_id, 'domain_id')
    ports = [base + OFFSET_DISCOVERY_MULTICAST]
    for pid in range(participants):
        ports += [base + OFFSET_DISCOVERY_UNICAST + PARTICIPANT_GAIN * pid,
                  base + OFFSET_USER_UNICAST + PARTICIPANT_GAIN * pid]
    return tuple(ports)


def _port_bound(port: int) -> bool:
    """True when UDP ``port`` cannot be bound on 0.0.0.0 (someone holds it).

    No ``SO_REUSEADDR``: a bind then fails against any socket on the port, whatever address
    or reuse flag the holder used (Linux semantics).
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(('0.0.0.0', port))
    except OSError as exc:
        return exc.errno in (errno.EADDRINUSE, errno.EACCES)
    finally:
        sock.close()
    return False


def domain_ports_in_use(domain_id: int, participants: int = PROBED_PARTICIPANTS) -> bool:
    """True when a DDS participant (of any program) appears to live on ``domain_id``."""
    return any(_port_bound(p) for p in domain_ports(domain_id, participants))


def default_lock_dir(env: Optional[Mapping[str, str]] = None) -> Path:
    """``$SUSPENSION_FATIGUE_DOMAIN_DIR`` or ``<tempdir>/suspension_fatigue-domains``."""
    env = os.environ if env is None else env
    custom = env.get(LOCK_DIR_ENV, '')
    return Path(custom) if custom else Path(tempfile.gettempdir()) / 'suspension_fatigue-domains'


def _ensure_lock_dir(path: Path) -> None:
    try:
        path.mkdir(parents=True)
    except FileExistsError:
        return
    try:                       # shared by every user of the host, like /tmp
        os.chmod(path, stat.S_IRWXU | stat.S_IRWXG | stat.S_IRWXO | stat.S_ISVTX)
    except OSError:
        pass


class DomainLease:
    """A DDS domain held for the lifetime of a run (context manager; :meth:`close` releases).

    Attributes
    ----------
    domain_id : int
    private : bool
        True when allocated here (locked); False for a domain joined on purpose.
    lock_path : Path or None
    """

    def __init__(self, domain_id: int, fd: Optional[int] = None,
                 lock_path: Optional[Path] = None):
        self.domain_id = int(domain_id)
        self._fd = fd
        self.lock_path = lock_path
        self.private = fd is not None

    @property
    def held(self) -> bool:
        """True while the lock is held (always False for a joined domain)."""
        return self._fd is not None

    def close(self) -> None:
        """Release the domain (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)

    def __enter__(self) -> 'DomainLease':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        kind = 'private' if self.private else 'joined'
        return f'DomainLease({self.domain_id}, {kind})'


def _try_lock(lock_dir: Path, domain_id: int) -> Optional[Tuple[int, Path]]:
    path = lock_dir / f'domain-{domain_id}.lock'
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | getattr(os, 'O_NOFOLLOW', 0)
                     | getattr(os, 'O_CLOEXEC', 0), 0o644)
    except OSError:
        return None            # e.g. another user's file we cannot open: treat as taken
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd, path


def allocate_domain(domains: Optional[Iterable[int]] = None,
                    lock_dir: Optional[Path] = None, start: Optional[int] = None,
                    participants: int = PROBED_PARTICIPANTS) -> DomainLease:
    """Lock a domain no one else on the host uses; return its :class:`DomainLease`.

    Parameters
    ----------
    domains : iterable of int, optional
        Candidates (default :data:`DOMAIN_RANGE`, inclusive).
    lock_dir : Path, optional
        Default :func:`default_lock_dir`.
    start : int, optional
        Where to begin the scan (default: spread by process id, so that simultaneous runs
        rarely contend for the same lock first); the scan wraps around.
    participants : int
        Participant ids whose ports are probed per domain.

    Raises
    ------
    DomainError
        Every candidate is locked by another run or has a live DDS participant.
    """
    if domains is None:
        domains = range(DOMAIN_RANGE[0], DOMAIN_RANGE[1] + 1)
    candidates = [validate_domain_id(d, 'domain_id') for d in domains]
    if not candidates:
        raise DomainError('no candidate DDS domain to allocate from')
    lock_dir = Path(lock_dir) if lock_dir is not None else default_lock_dir()
    _ensure_lock_dir(lock_dir)
    first = (os.getpid() if start is None else int(start)) % len(candidates)
    for k in range(len(candidates)):
        d = candidates[(first + k) % len(candidates)]
        got = _try_lock(lock_dir, d)
        if got is None:
            continue
        # Locked: no run of this tool uses d. Now no one else may either.
        if domain_ports_in_use(d, participants):
            fcntl.flock(got[0], fcntl.LOCK_UN)
            os.close(got[0])
            continue
        return DomainLease(d, got[0], got[1])
    raise DomainError(f'no free DDS domain in {candidates[0]}..{candidates[-1]} (each is '
                      f'locked by another run under {lock_dir} or has a live DDS participant); '
                      'name one with --domain-id')


def resolve_domain(domain_id: Optional[int] = None,
                   env: Optional[Mapping[str, str]] = None, **allocate_kwargs) -> DomainLease:
    """The domain of a run: ``domain_id`` if given (joined on purpose), else the user's
    ``ROS_DOMAIN_ID`` if set (joined on purpose), else a private one (:func:`allocate_domain`).
    """
    if domain_id is not None:
        return DomainLease(validate_domain_id(domain_id))
    env = os.environ if env is None else env
    user = env.get('ROS_DOMAIN_ID', '').strip()
    if user:
        return DomainLease(validate_domain_id(user, 'ROS_DOMAIN_ID'))
    return allocate_domain(**allocate_kwargs)
