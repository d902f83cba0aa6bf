"""Exception types that the command line turns into one-line messages.

Every error that is the user's input (a bad file, a bad argument) is raised as a subclass of
``ValueError`` so that library users can catch it with the standard type, and the CLI can print it
without a traceback.
"""

from __future__ import annotations

__all__ = ["DataFormatError", "PasmapError"]


class PasmapError(ValueError):
    """Base class for errors caused by user input (arguments, files, data)."""


class DataFormatError(PasmapError):
    """A data file is missing, malformed or inconsistent.

    The message always names the file (and, where it helps, the element or row) at fault.
    """
