"""Crash recovery of rosbag2-layout MCAP bags (pure; no rclpy).

A recorder killed with SIGKILL leaves an MCAP file without summary or footer (the writer
flushes complete chunks at least every ``flush_period``, :mod:`msg_tools.bag_write`). Indexed
readers refuse such a file; :func:`recover_bag` reads it as a stream (the ``mcap`` library's
``StreamReader`` record by record, no seeking, no index), keeps every complete record and every
chunk whose CRC checks, drops the torn tail and rewrites a valid bag with ``mcap.Writer`` plus
``metadata.yaml``. The source is never deleted.
"""
from __future__ import annotations

import io
import os
import shutil
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterator, Optional, Tuple

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, \
    Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from .bag_read import bag_files
from .bag_write import LIBRARY, MAGIC, PROFILE, TopicInfo, _parse_qos_yaml, _write_metadata
from .errors import InputFileError, ParameterError
from .outdir import OutputDir, final_name

__all__ = ['RecoveryReport', 'recover_bag']


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` found and wrote.

    ``complete`` is True when the source already had a footer (nothing was lost);
    ``dropped_bytes`` counts the unreadable tail; times are log times [ns].
    """

    source: str
    output: str
    complete: bool
    message_count: int
    topics: Dict[str, int]
    start_ns: Optional[int]
    end_ns: Optional[int]
    dropped_bytes: int
    corrupt_chunks: int

    def as_dict(self) -> Dict[str, Any]:
        return dict(self.__dict__)


def _records(f) -> Iterator[Tuple[Any, int]]:
    """Complete MCAP records of a stream (chunks not broken up) and the offset after each.

    Stops at the first incomplete record (a truncated tail) or after the footer.
    """
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        raise InputFileError(getattr(f, 'name', '?'), 'not an MCAP file (bad magic)')
    offset = len(MAGIC)
    while True:
        head = f.read(9)
        if len(head) < 9:
            return
        opcode, length = struct.unpack('<BQ', head)
        if length > 4 * 2 ** 30:
            return                                  # garbage length: the tail is torn
        body = f.read(length)
        if len(body) < length:
            return
        offset += 9 + length
        reader = StreamReader(io.BytesIO(head + body), skip_magic=True, emit_chunks=True)
        try:
            record = next(iter(reader.records))
        except StopIteration:
            continue
        except (McapError, struct.error, UnicodeDecodeError, ValueError):
            return                                  # a torn record: stop at the last good one
        yield record, offset
        if isinstance(record, Footer):
            return


def recover_bag(path, out=None, in_place: bool = False) -> RecoveryReport:
    """Rewrite a valid bag from a (possibly truncated) MCAP file by a non-seeking stream read.

    Every complete record is kept: schemas, channels, metadata and the messages of every chunk
    whose CRC checks; the torn tail (a partial record after a SIGKILL) is dropped. The result is
    a complete MCAP with summary and footer plus a fresh ``metadata.yaml``. The source is never
    deleted.

    Parameters
    ----------
    path : str or Path
        The bag directory (or its ``.mcap`` file).
    out : str or Path, optional
        A new (or empty) bag directory for the result; default ``<bag>.recovered`` beside the
        bag (``<name>.recovered`` for a staging directory ``<name>.partial-<pid>``). The
        run's ``params.yaml`` and ``summary.json`` are copied into it when present. Written
        in a staging sibling and moved into place at the end (:class:`msg_tools.outdir.
        OutputDir`).
    in_place : bool
        Instead, repair the bag in its own directory: the original MCAP file is kept as
        ``<file>.mcap.orig`` (and ``metadata.yaml`` as ``metadata.yaml.orig``), refused when
        such a copy already exists.

    Returns
    -------
    RecoveryReport
    """
    src_dir, src = bag_files(path)
    staging = None
    if in_place:
        if out is not None:
            raise ParameterError('--in-place', 'either --in-place or --out, not both', out)
        for kept in (src.with_name(src.name + '.orig'), src_dir / 'metadata.yaml.orig'):
            if kept.exists():
                raise InputFileError(kept, 'already exists (kept by an earlier in-place '
                                     'recover); move it away first')
        dst_dir = src_dir
        dst_name = src.name
    else:
        if out is None:
            out = src_dir.parent / f'{final_name(src_dir.name)}.recovered'
        staging = OutputDir(out, option='--out', overwrite=False,
                            overwrite_hint=' (or give another --out DIR)')
        dst_dir = staging.create()
        dst_name = f'{final_name(dst_dir.name)}_0.mcap'
    tmp = dst_dir / (dst_name + '.recovering')
    try:
        report = _recover_into(src, dst_dir, dst_name, tmp, in_place)
    except BaseException:
        if staging is not None:
            staging.discard()
        elif tmp.exists():
            tmp.unlink()                                  # our own partial file
        raise
    if staging is not None:
        for name in ('params.yaml', 'summary.json'):
            if (src_dir / name).is_file():
                shutil.copy2(src_dir / name, dst_dir / name)
        report.output = str(staging.commit())
    return report


def _recover_into(src: Path, dst_dir: Path, dst_name: str, tmp: Path,
                  in_place: bool) -> RecoveryReport:
    """Stream ``src`` into ``tmp``, then move it to ``dst_dir/dst_name`` (keeping the original
    as ``.orig`` when ``in_place``) and write ``metadata.yaml``.
    """
    src_size = src.stat().st_size
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    new_schema: Dict[int, int] = {}
    new_channel: Dict[int, int] = {}
    topics: Dict[int, TopicInfo] = {}
    complete = False
    corrupt = 0
    good_end = len(MAGIC)

    with open(src, 'rb') as f_in, open(tmp, 'wb') as f_out:
        writer = Writer(f_out, compression=CompressionType.NONE)
        started = False

        def start(profile: str = PROFILE, library: str = LIBRARY) -> None:
            nonlocal started
            if not started:
                writer.start(profile=profile, library=library)
                started = True

        def handle(record) -> None:
            if isinstance(record, Schema):
                if record.id not in schemas:
                    schemas[record.id] = record
                    new_schema[record.id] = writer.register_schema(record.name, record.encoding,
                                                                   record.data)
            elif isinstance(record, Channel):
                if record.id not in channels:
                    channels[record.id] = record
                    sid = new_schema.get(record.schema_id, 0)
                    new_channel[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, sid, dict(record.metadata))
                    schema = schemas.get(record.schema_id)
                    topics[record.id] = TopicInfo(
                        record.topic, schema.name if schema else '',
                        _parse_qos_yaml(record.metadata.get('offered_qos_profiles', '')),
                        record.metadata.get('topic_type_hash', ''))
            elif isinstance(record, Message):
                cid = new_channel.get(record.channel_id)
                if cid is None:
                    return                      # its channel record was lost: undecodable
                writer.add_message(cid, record.log_time, record.data, record.publish_time,
                                   record.sequence)
                info = topics[record.channel_id]
                info.message_count += 1
                info.first_ns = record.log_time if info.first_ns is None else \
                    min(info.first_ns, record.log_time)
                info.last_ns = record.log_time if info.last_ns is None else \
                    max(info.last_ns, record.log_time)
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name,
                                      record.media_type, record.data)

        for record, end in _records(f_in):
            if isinstance(record, Header):
                start(record.profile or PROFILE, record.library or LIBRARY)
                good_end = end
                continue
            start()
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except (McapError, ValueError, struct.error):
                    corrupt += 1
                    continue
                for r in inner:
                    handle(r)
            elif isinstance(record, (DataEnd, Footer)):
                complete = True
                good_end = src_size
                break
            else:
                handle(record)
            good_end = end
        start()
        writer.finish()
    final = dst_dir / dst_name
    if in_place:
        os.rename(src, src.with_name(src.name + '.orig'))        # the original is kept
        meta = dst_dir / 'metadata.yaml'
        if meta.exists():
            os.rename(meta, dst_dir / 'metadata.yaml.orig')
    os.replace(tmp, final)
    infos = list(topics.values())
    _write_metadata(dst_dir, dst_name, infos)
    firsts = [t.first_ns for t in infos if t.first_ns is not None]
    lasts = [t.last_ns for t in infos if t.last_ns is not None]
    return RecoveryReport(
        source=str(src), output=str(dst_dir), complete=complete,
        message_count=sum(t.message_count for t in infos),
        topics={t.name: t.message_count for t in infos},
        start_ns=min(firsts) if firsts else None, end_ns=max(lasts) if lasts else None,
        dropped_bytes=0 if complete else max(0, src_size - good_end), corrupt_chunks=corrupt)
