"""memetic-mj: memetic learning, genetic algorithms and eligibility-trace RL on a physics-based
truck-and-trailer backing task (after Hougen et al., "Memetic learning: a novel learning method
for multi-robot systems").

Packages, bottom up: :mod:`.rig` (the task, geometry, kinematic and MuJoCo backends, dm-control
environment), :mod:`.engine` (the streaming trials engine, eligibility traces), :mod:`.learners`
(ask/tell strategies and their registry), :mod:`.experiments` (specs, the training driver,
executors, reproduce), :mod:`.analysis` (curves, statistics, claims, plots) and :mod:`.tools`
(render, validate, bench); :mod:`.cli` on top.
"""

import importlib.util as _util

from memetic_mj.gl import default_gl as _default_gl

__version__ = "0.2.0"

_default_gl()

if _util.find_spec("gymnasium") is not None:  # the [gym] extra: register the Gymnasium ids
    from memetic_mj.envs import register_envs as _register_envs

    _register_envs()
