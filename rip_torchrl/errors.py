"""The one base of every error rip_torchrl raises for a bad input or a missing tool: each CLI catches
`RipError` and prints it as one line (`rip-<tool>: error: <message>`) with a non-zero exit, never a
traceback. Each subclass keeps the builtin base it had (ValueError for bad values, RuntimeError for a
failed step), so callers catching those still do."""

from __future__ import annotations


class RipError(Exception):
    """A problem the user can fix, with a message naming the file, key or value."""
