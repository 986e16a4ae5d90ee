"""The C heap of a solving process: keep freed memory instead of returning it to the kernel.

Ipopt and MUMPS allocate their factor and work space afresh at every iteration and free it
after. With glibc's default settings a block above the mmap threshold (128 KiB, raised
dynamically up to 32 MiB) is mapped for each allocation and unmapped at each free, and the
top of the heap is given back above 128 KiB: the next iteration then page-faults the same
memory in again, zeroed by the kernel. Measured on ``car_tracking`` at N = 1600: 14 700 page
faults a solve and 12 % of its time (about 40 against 35 ms an Ipopt iteration); at
N = 200 the blocks stay below the threshold and nothing changes.

:func:`keep_freed_memory` makes glibc serve every block from its heap
(``mallopt(M_MMAP_MAX, 0)``) and give back the heap's free top only beyond
:data:`TRIM_THRESHOLD` (``mallopt(M_TRIM_THRESHOLD, ...)``). The peak resident memory
stays that of the largest solve (115 MiB for the run above, with or without); a process
keeps up to :data:`TRIM_THRESHOLD` of freed memory for its next solve. Results do not
change: only where the bytes come from. :class:`~ocp_chained.optimal.Collocation` calls it
when it builds a solver, once a process; on a C library other than glibc it does nothing.
Set the environment variable ``OCP_CHAINED_KEEP_FREED_MEMORY=0`` to leave the allocator as
it is (a process that shares its heap with other work may prefer that).
"""
from __future__ import annotations

import ctypes
import os

__all__ = ["keep_freed_memory", "on_glibc", "TRIM_THRESHOLD", "ENVIRONMENT_VARIABLE"]

TRIM_THRESHOLD = 256 * 2**20
"""Bytes of free heap top glibc keeps before it gives memory back to the kernel."""

ENVIRONMENT_VARIABLE = "OCP_CHAINED_KEEP_FREED_MEMORY"
"""``0`` (or ``no``, ``false``, ``off``): leave the C allocator's settings alone."""

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # glibc <malloc.h>
_state = {"done": False, "applied": False}


def keep_freed_memory():
    """Set glibc's malloc to keep freed memory (see the module docstring), once a process.

    Returns
    -------
    bool
        Whether the settings are in force: ``False`` when the environment variable
        :data:`ENVIRONMENT_VARIABLE` turns them off, on a C library other than glibc, or
        when ``mallopt`` refused them.
    """
    if not _state["done"]:
        _state["done"] = True
        _state["applied"] = _apply()
    return _state["applied"]


def on_glibc():
    """Whether this process runs on glibc (the C library whose ``mallopt`` is set here)."""
    try:
        return (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc")
    except (ValueError, OSError, AttributeError):  # not a POSIX system that says
        return False


def _apply():
    if os.environ.get(ENVIRONMENT_VARIABLE, "1").strip().lower() in ("0", "no", "false", "off"):
        return False
    if not on_glibc():
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
