"""Errors of the bag reader and writer.

Bag errors derive from :class:`OSError` where they concern files (so the ``auv-planner``
dispatcher prints them as one line) and from :class:`ValueError` where the content is wrong.
"""
from __future__ import annotations

__all__ = ['BagError', 'BagWriteError', 'BagReadError', 'BagCorruptError',
           'BagTruncatedWarning', 'MessageDefinitionNotFound']


class BagError(OSError):
    """Base class of every bag error."""


class BagWriteError(BagError):
    """A bag cannot be created or written (exists already, unwritable directory, disk full).

    Whatever was flushed before the error stays readable; ``auv-planner bag repair`` rebuilds
    its summary and ``metadata.yaml``.
    """


class BagReadError(BagError):
    """A path is not a bag, or a file of it is not MCAP at all."""


class BagCorruptError(BagReadError):
    """A file's bytes fail one of its own checks (chunk, data-section or summary CRC, index
    ranges): the message names the file, the byte offset and what the damaged part held.

    ``damaged`` lists the :class:`..integrity.DamagedChunk` records found. Read such a bag with
    ``BagReader(path, skip_damaged=True)`` to get every undamaged message, or rewrite it without
    the damaged chunks with ``auv-planner bag repair``.
    """

    def __init__(self, message: str, damaged: list | None = None) -> None:
        super().__init__(message)
        self.damaged = list(damaged or [])


class BagTruncatedWarning(UserWarning):
    """A file of a bag ends early (crash, kill -9, disk full); only its valid prefix is read."""


class MessageDefinitionNotFound(LookupError):
    """No installed ``.msg`` file defines a message type (or one of its dependencies)."""
