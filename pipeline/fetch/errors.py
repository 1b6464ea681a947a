"""The one error type of ``robosaber fetch``."""

from __future__ import annotations


class FetchError(RuntimeError):
    """A fetch that cannot be done: the message names the id or URL and what went wrong.

    The CLI prints it without a traceback; nothing of the failed item has entered the inbox.
    """
