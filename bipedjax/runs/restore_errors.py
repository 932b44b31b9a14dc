"""Keeping a failed checkpoint restore to its one-line error (`bipedjax.runs.checkpoint`'s
CheckpointError), and the command lines' exit after one.

When one array of a checkpoint cannot be read, orbax stops its restore and closes its event loop,
but its reads of the other arrays go on: their leftovers would print about 100 lines of asyncio
and TensorStore errors around the one-line error. `install` drops exactly those; `exit_process`
ends a command line without finalizing the interpreter after a failed restore (TensorStore's
threads may still be finishing, and at finalization the hooks are gone).
"""

from __future__ import annotations

import os
import sys
import traceback
from typing import NoReturn


def _from_orbax(unraisable) -> bool:
    """Whether an unraisable exception comes from orbax's own code (a read coroutine of a failed
    restore)."""
    code = getattr(unraisable.object, "cr_code", None)
    if code is not None and "orbax" in code.co_filename:
        return True
    return any("orbax" in f.f_code.co_filename for f, _ in traceback.walk_tb(unraisable.exc_traceback))


def _closed_loop_callback(exc_type, exc, tb) -> bool:
    """Whether an exception is asyncio refusing a callback for a loop already closed (TensorStore's
    threads finishing reads for orbax's loop after a failed restore)."""
    frames = [f.f_code.co_filename for f, _ in traceback.walk_tb(tb)]
    return (exc_type is RuntimeError and str(exc) == "Event loop is closed" and bool(frames)
            and all(name.endswith(("asyncio/base_events.py", "asyncio\\base_events.py")) for name in frames))


_RESTORE_FAILED = False
"""Whether a restore failed in this process (`exit_process`)."""


def failed() -> None:
    """Note that a restore failed in this process."""
    global _RESTORE_FAILED
    _RESTORE_FAILED = True


def install() -> None:
    """Keep a failed restore to its one CheckpointError (installed before the first restore).

    When one array of a checkpoint cannot be read, orbax stops its restore and closes its event
    loop, but its reads of the other arrays go on: TensorStore's threads then hand their results
    to the closed loop ("RuntimeError: Event loop is closed", printed through sys.excepthook or,
    from TensorStore's own threads, sys.unraisablehook with no object), and the read coroutines
    raise again when Python finalizes them ("Exception ignored in: <coroutine ...
    _read_array_index_and_device_put>" with TensorStore's whole spec): about 100 lines, before and
    after the one-line error, for a checkpoint with one truncated file, some of the time. Exactly
    these are dropped; every other exception still reaches the previous hooks."""
    if getattr(sys.unraisablehook, "drops_orbax_leftovers", False):
        return
    previous_unraisable, previous_except = sys.unraisablehook, sys.excepthook

    def unraisable_hook(unraisable):
        closed_loop = _closed_loop_callback(unraisable.exc_type, unraisable.exc_value, unraisable.exc_traceback)
        if not (closed_loop or _from_orbax(unraisable)):
            previous_unraisable(unraisable)

    def except_hook(exc_type, exc, tb):
        if not _closed_loop_callback(exc_type, exc, tb):
            previous_except(exc_type, exc, tb)

    unraisable_hook.drops_orbax_leftovers = True
    sys.unraisablehook, sys.excepthook = unraisable_hook, except_hook


def exit_process(code: int) -> NoReturn:
    """End a command line with `code`. After a failed restore, without finalizing the interpreter:
    TensorStore's threads may still be finishing orbax's reads, and at finalization the hooks above
    are gone, so their leftovers would print after the one-line error."""
    if _RESTORE_FAILED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
