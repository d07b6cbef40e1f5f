"""Reading run logs back, clean or crashed: what replay, metrics and the regression tests build on.

:class:`LogReader` opens an MCAP file written by :mod:`bridges.recorder` (or any MCAP file whose topics
are in the name tree):

* a **clean** file (summary and footer present) is read with the indexed reader, in log-time order;
* a file whose writer was **killed** (no summary; ``make_reader`` fails on it) is read straight through
  record by record, keeping every complete chunk and stopping at the first incomplete record. The
  :class:`LogReport` then says how many bytes at the tail were lost.

Messages come out as :class:`LogMessage` (topic, log time = simulated ``stamp_ns``, payload); decode one
with :meth:`LogMessage.decode`. A file that is not MCAP at all raises :class:`LogError` (one line, for the
CLI's exit code 2)::

    reader = LogReader("logs/run.mcap")
    for m in reader.messages():
        ...
    print(reader.report.describe())
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"


class LogError(ValueError):
    """Not an MCAP file, or one too damaged to read anything from."""


@dataclass(frozen=True)
class LogMessage:
    topic: str
    log_time_ns: int
    data: bytes
    sequence: int = 0
    schema_name: str = ""
    message_encoding: str = ""

    def decode(self) -> Any:
        """The message as this project's dataclass (``bridges.zenoh.codecs``)."""
        from bridges.zenoh import codecs

        return codecs.decode_key(self.topic, self.data)


@dataclass
class LogReport:
    """How a log was read: ``indexed`` (clean file) or recovered straight through (``complete=False``)."""

    path: str
    size_bytes: int
    indexed: bool = False
    complete: bool = False  # footer reached
    messages: int = 0
    chunks: int = 0
    bytes_read: int = 0  # up to the end of the last complete record
    error: str = ""  # why reading stopped early, if it did
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def bytes_lost(self) -> int:
        return 0 if self.complete else max(0, self.size_bytes - self.bytes_read)

    def describe(self) -> str:
        """One line for users: how the file was read and what was lost."""
        if self.complete:
            how = "indexed" if self.indexed else "read through"
            return f"{self.path}: {self.messages} messages in {self.chunks} chunks ({how}), nothing lost"
        return (
            f"{self.path}: truncated log (writer did not finish): recovered {self.messages} messages in "
            f"{self.chunks} complete chunks; lost the last {self.bytes_lost} bytes "
            f"({self.bytes_lost / max(1, self.size_bytes):.1%} of the file) and any messages not yet "
            f"written when the writer stopped" + (f" [{self.error}]" if self.error else "")
        )


class LogReader:
    """Reads a run log (see the module docstring). Iterate :meth:`messages` once per pass."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        try:
            size = self.path.stat().st_size
            with open(self.path, "rb") as f:
                head = f.read(len(MAGIC))
        except OSError as e:
            raise LogError(f"cannot read {path}: {e.strerror or e}") from None
        if head != MAGIC:
            raise LogError(f"{path} is not an MCAP file")
        self.report = LogReport(str(path), size)
        self._summary = self._try_summary()
        if self._summary is None:
            self._check_header()
        self.report.indexed = self._summary is not None
        self.report.metadata = self._read_metadata()

    def _try_summary(self) -> Any:
        from mcap.reader import SeekingReader

        try:
            with open(self.path, "rb") as f, warnings.catch_warnings():
                warnings.simplefilter("ignore")
                summary = SeekingReader(f).get_summary()
        except Exception:  # a killed writer leaves no footer: McapError, EOFError, struct.error, ...
            return None
        return summary

    def _check_header(self) -> None:
        try:
            with open(self.path, "rb") as f:
                first = next(
                    iter(StreamReader(f, emit_chunks=True, record_size_limit=self.report.size_bytes).records)
                )
        except Exception:
            first = None
        if not isinstance(first, Header):
            raise LogError(f"{self.path} is damaged: no readable MCAP header after the magic")

    def _read_metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        if self._summary is not None:
            from mcap.reader import SeekingReader

            with open(self.path, "rb") as f:
                for m in SeekingReader(f).iter_metadata():
                    out[m.name] = dict(m.metadata)
            return out
        for rec in self._records_straight(metadata_only=True):
            if isinstance(rec, Metadata):
                out[rec.name] = dict(rec.metadata)
        return out

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (``seasar.run``, ``seasar.policies``, ``seasar.scenario``, ...)."""
        return self.report.metadata

    def topics(self) -> dict[str, str]:
        """topic -> schema name, from the summary (clean file) or a pass over the file (crashed)."""
        if self._summary is not None:
            return {
                c.topic: self._summary.schemas[c.schema_id].name if c.schema_id else ""
                for c in self._summary.channels.values()
            }
        out: dict[str, str] = {}
        schemas: dict[int, Schema] = {}
        for rec in self._records_straight():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                out[rec.topic] = schemas[rec.schema_id].name if rec.schema_id in schemas else ""
        return out

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[LogMessage]:
        """Every message (of ``topics`` if given): log-time order when indexed, file order otherwise.

        On the straight-through path :attr:`report` is updated as chunks are read (final once exhausted).
        """
        wanted = set(topics) if topics is not None else None
        if self._summary is not None:
            yield from self._messages_indexed(wanted)
        else:
            yield from self._messages_straight(wanted)

    def _messages_indexed(self, wanted: set[str] | None) -> Iterator[LogMessage]:
        from mcap.reader import SeekingReader

        n = 0
        with open(self.path, "rb") as f:
            reader = SeekingReader(f)
            for schema, channel, msg in reader.iter_messages(topics=list(wanted) if wanted else None):
                n += 1
                yield LogMessage(
                    channel.topic,
                    msg.log_time,
                    msg.data,
                    msg.sequence,
                    schema.name if schema else "",
                    channel.message_encoding,
                )
        stats = self._summary.statistics
        self.report.messages = n if wanted else (stats.message_count if stats else n)
        self.report.chunks = len(self._summary.chunk_indexes)
        self.report.complete = True
        self.report.bytes_read = self.report.size_bytes

    def _records_straight(self, metadata_only: bool = False) -> Iterator[Any]:
        """Records in file order, chunks broken up, stopping quietly at the first damaged record.

        Updates ``report.chunks``, ``bytes_read``, ``complete`` and ``error`` (not on a metadata-only pass).
        """
        size = self.report.size_bytes
        with open(self.path, "rb") as f:
            # f.tell() is the offset just past the last record read (the stream reader reads no further).
            reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
            it = iter(reader.records)
            chunks, good = 0, len(MAGIC)
            complete, error = False, ""
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    complete = True
                    break
                except Exception as e:  # EOF inside a record, a length past the end, a bad opcode...
                    error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
                    break
                if isinstance(rec, Chunk):
                    if metadata_only:
                        good = f.tell()
                        continue
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as e:
                        error = f"damaged chunk: {e}"
                        break
                    chunks += 1
                    good = f.tell()
                    yield from inner
                    continue
                good = f.tell()
                yield rec
                if isinstance(rec, Footer):
                    complete = True
                    break
            if not metadata_only:
                self.report.chunks = chunks
                self.report.bytes_read = size if complete else good
                self.report.complete = complete
                self.report.error = error

    def _messages_straight(self, wanted: set[str] | None) -> Iterator[LogMessage]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        n = 0
        for rec in self._records_straight():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                sc = schemas.get(ch.schema_id)
                n += 1
                self.report.messages = n
                yield LogMessage(
                    ch.topic, rec.log_time, rec.data, rec.sequence, sc.name if sc else "", ch.message_encoding
                )
        self.report.messages = n


def read_log(
    path: str | os.PathLike, topics: Iterable[str] | None = None
) -> tuple[list[LogMessage], LogReport]:
    """All messages of a log and the report of how it was read (convenience for tests and small logs)."""
    reader = LogReader(path)
    msgs = list(reader.messages(topics))
    return msgs, reader.report
