"""The one way the project compiles a kernel: :func:`compiled`.

``compiled(f)`` is ``numba.njit(cache=True, nogil=True)(f)``, applied by a call after the
function rather than as a decorator. The compiled code is the same; the difference is for
mutation testing: mutmut leaves decorated functions alone, and a plain ``def`` lets it mutate
every kernel.

Under mutmut (``make mutants``) a kernel is a trampoline that picks the original or the mutant
under test at every call, which numba cannot compile. There ``compiled`` returns a
:class:`MutantKernel`, which compiles the variant mutmut has made active (the mutant if it is
this kernel's, else the original) at its first call with that mutant, so each mutant runs
compiled through the same tests, at the project's own speed. In mutmut's coverage pass (which
maps tests to the functions they reach) and its check run, kernels run as plain Python through
their trampolines, as under ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import sys
import types

import numba


def _mutmut_variants(fn) -> dict | None:
    """The dict of variants mutmut generated for ``fn`` (``_mutmut_orig`` and each mutant by
    name), or None when ``fn`` is not one of mutmut's trampolines."""
    mod = sys.modules.get(getattr(fn, "__module__", ""), None)
    variants = getattr(mod, "__dict__", {}).get(f"mutants_x_{getattr(fn, '__name__', '')}__mutmut")
    return variants if isinstance(variants, dict) else None


def _active_mutant() -> str:
    """The mutant mutmut has made active in this process ("" for none; "stats", "fail")."""
    trampoline = sys.modules.get("mutmut.mutation.trampoline")
    return getattr(trampoline, "_mutant_under_test", "") if trampoline is not None else ""


class MutantKernel:
    """A kernel under mutmut: compiled, per active mutant, as the variant that mutant makes it.

    Python callers keep calling this object; numba code calls compiled variants. A variant is
    compiled with a copy of its module's globals in which every kernel it calls is that kernel's
    compiled variant for the same mutant, so the module's own globals are never changed and a
    process forked for another mutant starts clean. A kernel that neither is the active mutant's
    nor calls it shares the original's compiled code (compiled once, in the process mutmut forks
    from); only the mutated kernel and its callers are compiled again in each mutant's process."""

    def __init__(self, fn, variants: dict, inline: bool = False):
        self.fn, self.variants, self.inline = fn, variants, inline
        self.module, self.name = fn.__module__, fn.__name__
        self._compiled: dict[str, object] = {}

    def _variant(self, active: str):
        module, _, mutant = active.rpartition(".")
        if module == self.module and mutant in self.variants:
            return self.variants[mutant]
        return self.variants["_mutmut_orig"]

    def _callees(self) -> list[MutantKernel]:
        g = sys.modules[self.module].__dict__
        names = self.variants["_mutmut_orig"].__code__.co_names
        return [g[n] for n in names if isinstance(g.get(n), MutantKernel) and g[n] is not self]

    def _key(self, active: str) -> str:
        """``active`` where this kernel or one it calls is the active mutant's, else "" (the original)."""
        mine = self._variant(active) is not self.variants["_mutmut_orig"]
        return active if mine or any(k._key(active) for k in self._callees()) else ""

    def dispatcher(self, active: str):
        key = self._key(active)
        if key not in self._compiled:
            variant = self._variant(key)
            g = dict(sys.modules[self.module].__dict__)
            for name in variant.__code__.co_names:  # the kernels this variant calls, compiled for the same mutant
                if isinstance(g.get(name), MutantKernel) and g[name] is not self:
                    g[name] = g[name].dispatcher(key)
            fn = types.FunctionType(variant.__code__, g, variant.__name__, variant.__defaults__, variant.__closure__)
            opts = {"inline": "always"} if self.inline else {}
            self._compiled[key] = numba.njit(nogil=True, **opts)(fn)  # not cached on disk: the callees differ by mutant
        return self._compiled[key]

    def __call__(self, *args):
        active = _active_mutant()
        if active in ("stats", "fail"):  # the coverage pass and the check run: plain Python, through the trampoline
            return self.fn(*args)
        return self.dispatcher(active)(*args)


def compiled(fn, inline: bool = False):
    """``fn`` compiled by numba (nopython, cached on disk, releasing the GIL); under mutmut a
    :class:`MutantKernel` that compiles the active variant (module text). ``inline=True`` for a
    small per-rig function other kernels call in their loops: numba inlines it into each caller
    (no call, no reference counting of its array arguments per rig)."""
    variants = _mutmut_variants(fn)
    if variants is not None:
        return MutantKernel(fn, variants, inline)
    if inline:
        return numba.njit(nogil=True, inline="always")(fn)
    return numba.njit(cache=True, nogil=True)(fn)
