"""memetic-mj: memetic learning, genetic algorithms and eligibility-trace RL on a physics-based
truck-and-trailer backing task (after Hougen et al., "Memetic learning: a novel learning method
for multi-robot systems").

Packages, bottom up: :mod:`.rig` (the task, geometry, kinematic and MuJoCo backends, dm-control
environment, offscreen frames), :mod:`.engine` (the streaming trials engine, eligibility traces,
a random-table client), :mod:`.learners` (ask/tell strategies, their registry and entry-point
plug-ins), :mod:`.analysis` (the study layer: study files, loaded experiments, claims and their
four verdicts, statistics, curves, the fleet clock, the curves' TOST, plots), :mod:`.experiments`
(specs, the training driver, executors, reproduce and ablate over a study), :mod:`.envs`
(Gymnasium) and :mod:`.tools` (render, validate, bench, plan, plot, compare); :mod:`.cli` on top.
The paper's study is data: ``memetic_mj/studies/paper.toml``.
"""

import importlib.abc as _abc
import importlib.util as _util
import sys as _sys

from memetic_mj.gl import default_gl as _default_gl

__version__ = "0.3.0"

_default_gl()


class _RegisterAfterImport(_abc.MetaPathFinder):
    """Registers the Gymnasium ids as soon as Gymnasium is imported (it costs 0.4 s to import,
    which a command or a worker process that never uses it should not pay)."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        _sys.meta_path.remove(self)
        spec = _util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


class _Loader(_abc.Loader):
    def __init__(self, inner):
        self.inner = inner

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        from memetic_mj.envs import register_envs

        register_envs()

    def __getattr__(self, name):
        return getattr(self.inner, name)


if "gymnasium" in _sys.modules:  # the [gym] extra, already imported: register the ids now
    from memetic_mj.envs import register_envs as _register_envs

    _register_envs()
elif _util.find_spec("gymnasium") is not None:  # installed: register them when it is imported
    _sys.meta_path.insert(0, _RegisterAfterImport())
