"""Logging set-up for the daemon: plain lines on a terminal, syslog priority prefixes for journald.

When stderr is connected to the journal (systemd sets ``$JOURNAL_STREAM`` to ``DEVICE:INODE`` of that
stream), each line starts with ``<N>``, the syslog priority journald strips and stores as PRIORITY=
(sd-daemon(3)): ``<3>`` error and critical, ``<4>`` warning, ``<6>`` info, ``<7>`` debug. Elsewhere
(a terminal, a pipe, a test) the lines carry no prefix.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import TextIO

#: syslog priority per logging level (sd-daemon(3) prefixes)
PRIORITY = {
    logging.CRITICAL: 2,
    logging.ERROR: 3,
    logging.WARNING: 4,
    logging.INFO: 6,
    logging.DEBUG: 7,
}

FORMAT = "%(levelname)s %(name)s: %(message)s"


def syslog_priority(levelno: int) -> int:
    """The syslog priority (0 emergency .. 7 debug) of a logging level; levels in between round down."""
    for level in sorted(PRIORITY, reverse=True):
        if levelno >= level:
            return PRIORITY[level]
    return 7


class JournalFormatter(logging.Formatter):
    """Prefixes every line of a record with ``<N>`` (a multi-line record keeps its priority)."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{syslog_priority(record.levelno)}>"
        return "\n".join(prefix + line for line in super().format(record).splitlines() or [""])


def stream_is_journal(stream: TextIO, environ: dict[str, str] | None = None) -> bool:
    """True when ``stream`` is the journald stream named by ``$JOURNAL_STREAM`` (device and inode match)."""
    value = (os.environ if environ is None else environ).get("JOURNAL_STREAM", "")
    dev, sep, ino = value.partition(":")
    if not sep:
        return False
    try:
        st = os.fstat(stream.fileno())
        return st.st_dev == int(dev) and st.st_ino == int(ino)
    except (OSError, ValueError, AttributeError):
        return False


def setup_logging(level: str, stream: TextIO | None = None, environ: dict[str, str] | None = None) -> bool:
    """Configure the root logger on ``stream`` (stderr); returns True when priority prefixes are on."""
    out = sys.stderr if stream is None else stream
    journal = stream_is_journal(out, environ)
    handler = logging.StreamHandler(out)
    handler.setFormatter(JournalFormatter(FORMAT) if journal else logging.Formatter(FORMAT))
    logging.basicConfig(level=getattr(logging, level), handlers=[handler], force=True)
    return journal


def error_line(text: str, stream: TextIO | None = None) -> None:
    """One error line on stderr, with the ``<3>`` priority prefix when stderr is the journal."""
    out = sys.stderr if stream is None else stream
    prefix = f"<{PRIORITY[logging.ERROR]}>" if stream_is_journal(out) else ""
    print(prefix + text, file=out, flush=True)
