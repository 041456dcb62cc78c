"""memetic_mj.jit.compiled under mutation testing: a kernel mutmut has mutated runs compiled as
the active mutant's variant, kernels that call it are compiled against that variant, and the
others keep the original's compiled code; mutmut's coverage pass runs plain Python."""

import importlib.util
import sys
import types

import numba
import numpy as np
import pytest

from memetic_mj import jit

# the shape of mutmut's generated code: a dict of variants, a trampoline under the original name
SOURCE = """
import numpy as np
from memetic_mj.jit import compiled

CALLS = []
mutants_x_inner__mutmut = {}
mutants_x_outer__mutmut = {}


def _active():
    import sys
    return sys.modules["mutmut.mutation.trampoline"]._mutant_under_test


def _trampoline(variants, *args):
    module, _, name = _active().rpartition(".")
    CALLS.append(name)
    f = variants.get(name) if module == __name__ else None
    return (f or variants["_mutmut_orig"])(*args)


def inner(x):
    return _trampoline(mutants_x_inner__mutmut, x)


def x_inner__mutmut_orig(x):
    return x + 1.0


def x_inner__mutmut_1(x):
    return x + 2.0


mutants_x_inner__mutmut.update({"_mutmut_orig": x_inner__mutmut_orig, "x_inner__mutmut_1": x_inner__mutmut_1})
inner = compiled(inner)


def outer(a):
    return _trampoline(mutants_x_outer__mutmut, a)


def x_outer__mutmut_orig(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += inner(a[i])
    return s


def x_outer__mutmut_1(a):
    s = 0.0
    for i in range(a.shape[0]):
        s -= inner(a[i])
    return s


mutants_x_outer__mutmut.update({"_mutmut_orig": x_outer__mutmut_orig, "x_outer__mutmut_1": x_outer__mutmut_1})
outer = compiled(outer)
"""


@pytest.fixture
def kernels(tmp_path, monkeypatch):
    fake = types.ModuleType("mutmut.mutation.trampoline")
    fake._mutant_under_test = ""
    monkeypatch.setitem(sys.modules, "mutmut.mutation.trampoline", fake)
    path = tmp_path / "fake_kernels.py"
    path.write_text(SOURCE)
    spec = importlib.util.spec_from_file_location("fake_kernels", path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "fake_kernels", mod)
    spec.loader.exec_module(mod)
    return mod, fake


def test_each_active_mutant_runs_compiled_and_callers_see_it(kernels):
    mod, fake = kernels
    a = np.array([0.0, 1.0, 2.0])
    assert isinstance(mod.inner, jit.MutantKernel) and isinstance(mod.outer, jit.MutantKernel)
    assert mod.outer(a) == 6.0 and mod.inner(1.0) == 2.0  # the originals
    orig = mod.outer.dispatcher("")
    assert isinstance(orig, numba.core.registry.CPUDispatcher) and not mod.CALLS  # compiled: no trampoline ran
    fake._mutant_under_test = "fake_kernels.x_inner__mutmut_1"
    assert mod.inner(1.0) == 3.0 and mod.outer(a) == 9.0  # the caller is compiled against the mutated callee
    fake._mutant_under_test = "fake_kernels.x_outer__mutmut_1"
    assert mod.outer(a) == -6.0 and mod.inner(1.0) == 2.0
    fake._mutant_under_test = "memetic_mj.rig.task.x_wrap_angle__mutmut_3"  # another module's mutant
    assert mod.outer.dispatcher(fake._mutant_under_test) is orig and mod.outer(a) == 6.0
    assert mod.inner.dispatcher("fake_kernels.x_outer__mutmut_1") is mod.inner.dispatcher("")  # a callee is not recompiled
    assert not mod.CALLS


def test_the_coverage_pass_and_the_check_run_go_through_the_trampolines(kernels):
    mod, fake = kernels
    fake._mutant_under_test = "stats"
    assert mod.outer(np.array([0.0, 1.0])) == 3.0
    assert mod.CALLS == ["stats", "stats", "stats"]  # outer, then inner twice: every function is seen
    fake._mutant_under_test = "fail"
    mod.CALLS.clear()
    mod.inner(1.0)
    assert mod.CALLS == ["fail"]


def test_outside_mutmut_compiled_is_plain_numba():
    def f(x):
        return x * 2

    g = jit.compiled(f)
    assert isinstance(g, numba.core.registry.CPUDispatcher) and g(3) == 6
