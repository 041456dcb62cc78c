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

import importlib.util as _util

from memetic_mj.gl import default_gl as _default_gl

__version__ = "0.3.0"

_default_gl()

if _util.find_spec("gymnasium") is not None:  # the [gym] extra: register the Gymnasium ids
    from memetic_mj.envs import register_envs as _register_envs

    _register_envs()
