"""Warm starts (``train --init-from DIR``): each run starts from a saved experiment's policies,
run r from the source's run r: RL from its table and scores, SARSA from its action values, the
GA from its population, memetic learning from its population and scores (each learner's
``warm_keys``). The learner's own initialisation still draws its random tables first and the
saved arrays replace them, so a warm run draws every later number (start states, operators) as
the same run from scratch does: warm and cold runs of one seed are matched pairs.

The source is identified by the SHA-256 of its ``policies.npz``: a warm start is part of the
experiment's identity (config.json, the chunks' key), and a source that changed afterwards is
refused rather than silently mixed in.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError

FILES = ("config.json", "policies.npz")


def fingerprint(folder: str | Path) -> str:
    """SHA-256 of the source's ``policies.npz``."""
    h = hashlib.sha256()
    with open(Path(folder) / "policies.npz", "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _folder(init_from: str) -> Path:
    d = Path(init_from)
    if d.is_file():
        raise ConfigError(f"--init-from {init_from} is a file, not an experiment folder")
    if not d.is_dir():
        raise ConfigError(f"--init-from {init_from}: no such folder (expected a train or reproduce experiment folder)")
    missing = [f for f in FILES if not (d / f).is_file()]
    if missing:
        raise ConfigError(f"--init-from {init_from}: no {' or '.join(missing)} (expected a finished experiment folder)")
    return d


def source_record(spec) -> dict:
    """What the warm start's source is (config.json's ``init_from``), after checking that it
    serves ``spec``: a finished experiment with at least ``spec.runs`` runs, tables of the same
    states, and every array the learner starts from (``warm_keys``) in the shape its state has."""
    from memetic_mj.readers import experiment_config, read_policies_npz
    from memetic_mj.rng import RunRngs

    d = _folder(spec.init_from)
    meta, cfg = experiment_config(d / "config.json", "--init-from")
    if meta.get("status", "complete") != "complete":
        raise ConfigError(f"--init-from {spec.init_from}: the experiment is not finished (status {meta.get('status')!r})")
    n_states = spec.config.task.n_states
    if cfg.task.n_states != n_states:
        raise ConfigError(f"--init-from {spec.init_from}: its tables have {cfg.task.n_states} states, this task {n_states}")
    if meta["runs"] < spec.runs:
        raise ConfigError(f"--init-from {spec.init_from}: it holds {meta['runs']} runs, fewer than the {spec.runs} asked for")
    saved = read_policies_npz(d / "policies.npz", meta, n_states, "--init-from")
    algo = spec.algo
    state = algo.init(spec.config, RunRngs.from_seed(0, 1), spec.steps)
    for key in algo.warm_keys:
        if key not in saved:
            raise ConfigError(
                f"--init-from {spec.init_from}: its policies.npz has no '{key}', which {spec.learner} starts from "
                f"(its learner: {meta['learner']})"
            )
        if saved[key].shape[1:] != state[key].shape[1:]:
            raise ConfigError(
                f"--init-from {spec.init_from}: its '{key}' is {saved[key].shape[1:]} per run, {spec.learner} here needs "
                f"{state[key].shape[1:]} (population or states differ)"
            )
    return {"learner": meta["learner"], "backend": meta["backend"], "runs": meta["runs"], "policies_sha256": fingerprint(d)}


def warm_arrays(spec, first: int, n: int) -> dict[str, np.ndarray]:
    """The source's arrays the learner starts from, for runs [first, first + n); the source must
    still be the one config.json records (its fingerprint)."""
    from memetic_mj.readers import load_npz

    d = _folder(spec.init_from)
    if spec.init_sha256 is not None and fingerprint(d) != spec.init_sha256:
        raise ConfigError(f"--init-from {spec.init_from}: its policies.npz changed since this experiment began")
    saved = load_npz(d / "policies.npz", "--init-from")
    return {k: np.asarray(saved[k][first : first + n]) for k in spec.algo.warm_keys}


def warm_start(spec, state: dict, first: int, n: int) -> None:
    """Replace the learner's initial arrays of runs [first, first + n) by the source's."""
    if spec.init_from is None:
        return
    spec.algo.warm_start(spec.config, state, warm_arrays(spec, first, n))
