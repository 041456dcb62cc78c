"""Random streams: one ``numpy.random.Generator`` per independent run.

Every stochastic function takes an explicit generator. Array code vectorized over runs takes
:class:`RunRngs` (one Generator per run, from ``SeedSequence(seed).spawn(runs)``) and draws each
run's numbers from that run's own stream, so a run's results never depend on which other runs
share its batch, chunk, worker or thread. Hot paths draw only uniforms through :func:`uniform`;
operators turn them into choices, so both kinds of generator are served by one code path.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class RunRngs:
    """One Generator per run; ``uniform(rngs, (R, ...))`` stacks each run's own draws."""

    def __init__(self, generators: Sequence[np.random.Generator]):
        self.generators = list(generators)

    @classmethod
    def from_seed(cls, seed: int, runs: int, subset: Sequence[int] | None = None) -> RunRngs:
        """Streams for runs ``subset`` (default: all) of an experiment seeded with ``seed``."""
        children = np.random.SeedSequence(seed).spawn(runs)
        idx = range(runs) if subset is None else subset
        return cls([np.random.default_rng(children[i]) for i in idx])

    def subset(self, idx) -> RunRngs:
        """The streams of runs ``idx`` (positions in this object), in that order; shared, not copied."""
        return RunRngs([self.generators[i] for i in idx])

    def __len__(self) -> int:
        return len(self.generators)

    def state(self) -> list[dict]:
        """Bit-generator states (JSON-able), for checkpoints."""
        return [g.bit_generator.state for g in self.generators]

    def set_state(self, states: list[dict]) -> None:
        for g, s in zip(self.generators, states, strict=True):
            g.bit_generator.state = s


Rng = np.random.Generator | RunRngs


def uniform(rng: Rng, shape: tuple[int, ...]) -> np.ndarray:
    """Uniform [0, 1) draws of ``shape``; with :class:`RunRngs`, shape[0] must be the run count."""
    if isinstance(rng, np.random.Generator):
        return rng.random(shape)
    if isinstance(rng, RunRngs):
        if not shape or shape[0] != len(rng):
            raise ValueError(f"shape {shape} must lead with the run count {len(rng)}")
        return np.stack([g.random(shape[1:]) for g in rng.generators])
    raise TypeError(f"expected numpy.random.Generator or RunRngs, got {type(rng).__name__}")


def uniform_in_turn(rng: Rng, n: int, sizes: tuple[int, ...]) -> np.ndarray:
    """(n, sum(sizes)) uniforms for ``n`` runs: each kind of draw, ``sizes[k]`` per run, as the
    calls ``uniform(rng, (n, sizes[0]))``, ``uniform(rng, (n, sizes[1]))``, ... would draw them,
    side by side. With :class:`RunRngs` a run's kinds follow each other in its own stream, so
    one call draws them all."""
    if isinstance(rng, RunRngs):
        return uniform(rng, (n, sum(sizes)))
    return np.concatenate([uniform(rng, (n, m)) for m in sizes], axis=1)
