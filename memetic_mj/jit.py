"""The one way the project compiles a kernel: :func:`compiled`.

``compiled(f)`` is ``numba.njit(cache=True, nogil=True)(f)``, applied by a call after the
function rather than as a decorator. The compiled code is the same; the difference is for
mutation testing: mutmut leaves decorated functions alone, and a plain ``def`` lets it mutate
every kernel. ``make mutants`` runs with ``NUMBA_DISABLE_JIT=1``, under which ``compiled``
returns the Python function itself, so each mutant runs as plain Python through the same tests.
"""

from __future__ import annotations

import numba


def compiled(fn):
    """``fn`` compiled by numba (nopython, cached on disk, releasing the GIL)."""
    return numba.njit(cache=True, nogil=True)(fn)
