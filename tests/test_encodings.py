"""Meme encodings (memetic_mj.encoding): the active memes, the vote, the eligibility raises and
the neighbours of each built-in encoding against hand-computed small cases; the compiled path
against numpy's reference; every learner on every encoding; the default bit for bit."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import train

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.encoding import ENCODINGS, DistanceGrid, Grid, NonUniformGrid, TileCoding, encoding_from_table
from memetic_mj.engine.eligibility import SlotTraces, TraceConfig
from memetic_mj.learners import Config, config_from_dict
from memetic_mj.rig import make_backend
from memetic_mj.rig.task import encode, sample_start, state_index

D = np.radians
BUILT_IN = [Grid(), NonUniformGrid(), TileCoding(), DistanceGrid()]


def task_with(enc, **kw) -> TaskConfig:
    return dataclasses.replace(TaskConfig(**kw), encoding=enc).validate()


def cfg_with(enc, **kw) -> Config:
    return dataclasses.replace(Config(), task=task_with(enc, **kw)).validate()


# -- the active memes -------------------------------------------------------------------------


def test_the_uniform_grid_is_the_papers_state_index_everywhere():
    """At the bin edges (lower edge inclusive), past the limits (clipped), at the wrap and at
    NaN, the grid's one meme is state_index's state, compiled and in numpy's reference."""
    task = task_with(Grid())
    edges = D(np.arange(-90.0, 90.1, 22.5))
    h = np.concatenate([edges, D([-179.9, 179.9, 100.0, -95.0, 0.0]), [np.nan]])
    hh, gg = (a.ravel() for a in np.meshgrid(h, h, indexing="ij"))
    want = state_index(hh, gg, 8)
    assert np.array_equal(encode(hh, gg, 5.0, task)[:, 0], want)
    assert np.array_equal(Grid().active(hh, gg, 5.0, task)[:, 0], want)
    assert int(encode(D(0.0), D(-22.5), 3.0, task)[0, 0]) == 4 * 8 + 3  # -22.5 deg is bin 3's lower edge
    assert int(encode(D(90.0), D(-90.0), 3.0, task)[0, 0]) == 7 * 8 + 0


def test_the_nonuniform_grid_is_finer_near_zero():
    """power 2, 8 bins: edges at -90, -50.625, -22.5, -5.625, 0, 5.625, 22.5, 50.625, 90 deg."""
    enc = NonUniformGrid(power=2.0)
    assert np.allclose(np.degrees(enc.edges(8)), [-90, -50.625, -22.5, -5.625, 0, 5.625, 22.5, 50.625, 90])
    task = task_with(enc)
    e = enc.edges(8)
    cases = [  # (hitch, goal) -> meme = hitch cell * 8 + goal cell
        ((D(3.0), D(-30.0)), 4 * 8 + 1),
        ((e[5], e[3]), 5 * 8 + 3),  # each value on a lower edge: that cell
        ((np.nextafter(e[5], -1), np.nextafter(e[3], -1)), 4 * 8 + 2),  # just below: the cell before
        ((D(-89.0), D(89.0)), 0 * 8 + 7),
        ((D(120.0), np.nan), 7 * 8 + 0),  # past the limit: the last cell; NaN: the first
    ]
    for (h, g), want in cases:
        assert int(encode(h, g, 4.0, task)[0, 0]) == want, (h, g)
        assert int(enc.active(h, g, 4.0, task)[0, 0]) == want
    assert task.n_states == 64 and task.memes_per_step == 1


def test_tile_coding_activates_one_tile_per_offset_tiling():
    """4 tilings of 9 x 9 tiles (bin width 22.5 deg), tiling t shifted by t/4 of a bin in hitch
    and (3t mod 4)/4 in goal: at (10, -10) deg the tiles are hand-computed."""
    enc = TileCoding(tilings_n=4)
    task = task_with(enc)
    assert task.n_states == 4 * 81 and task.memes_per_step == 4
    # tiling t: hitch cell = #{j in 1..8: -90 + 22.5 (j - t/4) <= 10}, goal likewise with (3t mod 4)/4
    want = [0 + 4 * 9 + 3, 81 + 4 * 9 + 4, 162 + 4 * 9 + 4, 243 + 5 * 9 + 3]
    assert encode(D(10.0), D(-10.0), 4.0, task)[0].tolist() == want
    assert enc.active(D(10.0), D(-10.0), 4.0, task)[0].tolist() == want
    assert encode(0.0, 0.0, 4.0, task)[0].tolist() == [40, 121, 202, 283]
    # tiling 1's first hitch edge is at -90 + 22.5 * 0.75 deg: just above it cell 1, just below cell 0
    (edge,) = enc.planes(task)[1].hitch_edges[1:2]
    assert math.isclose(math.degrees(edge), -90 + 22.5 * 0.75)
    assert encode(edge + 1e-12, 0.0, 4.0, task)[0, 1] == 81 + 1 * 9 + 4
    assert encode(edge - 1e-12, 0.0, 4.0, task)[0, 1] == 81 + 0 * 9 + 4
    tl = enc.tilings(task)
    assert (tl.scale > 0)[:, :2].all() and (tl.scale[:, 2] == 0).all()  # equal cells on both angles: no search
    # past the limits: the first and last tiles; the tiles cover the angles' whole range
    assert encode(D(-120.0), D(120.0), 4.0, task)[0].tolist() == [0 * 9 + 8, 81 + 0 * 9 + 8, 162 + 8, 243 + 8]
    assert encode(np.nan, np.nan, 4.0, task)[0].tolist() == [0, 81, 162, 243]


def test_the_distance_grid_adds_bands_between_the_goal_and_the_start():
    """3 bands over (1, 8) m: edges at 1 + 7/3 and 1 + 14/3 m; band b's memes are b * 64 + the
    grid's."""
    enc = DistanceGrid(bands=3)
    task = task_with(enc)
    e = enc.distance_edges(task)
    assert np.allclose(e, [1 + 7 / 3, 1 + 14 / 3]) and task.n_states == 192
    grid = 4 * 8 + 4
    for dist, band in [(1.5, 0), (e[0], 1), (np.nextafter(e[0], 0), 0), (5.0, 1), (e[1], 2), (30.0, 2), (np.nan, 0)]:
        assert int(encode(0.0, 0.0, dist, task)[0, 0]) == band * 64 + grid, dist
        assert int(enc.active(0.0, 0.0, dist, task)[0, 0]) == band * 64 + grid


@pytest.mark.parametrize("enc", BUILT_IN[1:] + [TileCoding(tilings_n=3), NonUniformGrid(power=3.5), DistanceGrid(bands=5)])
def test_the_compiled_memes_are_numpys_reference(enc):
    task = task_with(enc, n_bins=6)
    rng = np.random.default_rng(0)
    h, g = rng.uniform(-2.0, 2.0, 4000), rng.uniform(-2.0, 2.0, 4000)
    d = rng.uniform(0.0, 12.0, 4000)
    h[:5], g[5:10], d[10:15] = np.nan, np.nan, np.nan
    got, ref = encode(h, g, d, task), enc.active(h, g, d, task)
    assert np.array_equal(got, ref)
    assert got.min() >= 0 and got.max() < task.n_states
    tl = enc.tilings(task)
    for t in range(tl.k):  # each tiling's memes lie in its own block (the tilings are disjoint)
        hi = tl.base[t + 1] if t + 1 < tl.k else task.n_states
        assert ((got[:, t] >= tl.base[t]) & (got[:, t] < hi)).all()


# -- the neighbours ---------------------------------------------------------------------------


def test_neighbours_stay_on_their_plane():
    """The 3 x 3 neighbourhood (centre, four edge neighbours, corners) within one tiling, or one
    distance band; -1 off its edge. The grid's is the paper's (memetic.neighbourhood)."""
    from memetic_mj.learners.memetic import neighbourhood

    assert np.array_equal(Grid().neighbourhood(TaskConfig()), neighbourhood(8))
    tiles = TileCoding(tilings_n=4)
    nb = tiles.neighbourhood(task_with(tiles))
    assert nb[:, 81].tolist() == [81, -1, 90, -1, 82, -1, -1, -1, 91]  # tiling 1's corner tile
    assert nb[:, 80].tolist() == [80, 71, -1, 79, -1, 70, -1, -1, -1]  # tiling 0's last tile
    dist = DistanceGrid(bands=3)
    nb = dist.neighbourhood(task_with(dist))
    assert nb[:, 64].tolist() == [64, -1, 72, -1, 65, -1, -1, -1, 73]  # band 1's first cell
    assert nb[:, 64 + 36].tolist() == [100, 92, 108, 99, 101, 91, 93, 107, 109]


# -- the vote ---------------------------------------------------------------------------------


def test_the_vote_weighs_each_active_meme_by_its_score():
    """Signed votes: + for action 1, - for action 0, of weight score + vote_floor (1 without
    scores); a tie goes to the first tiling's meme."""
    enc = TileCoding(vote_floor=0.1)
    tables = np.array([1, 0, 0, 1], np.int8)
    scores = np.array([0.5, 0.2, 0.0, 0.0])
    assert np.allclose(enc.vote_weights(tables, scores), [0.6, -0.3, -0.1, 0.1])
    assert np.array_equal(enc.vote_weights(tables, None), [1.0, -1.0, -1.0, 1.0])


def _tile_trials(enc, scores=None, on_step=None, n=200, seed=3):
    cfg = cfg_with(enc)
    task = cfg.task
    rng = np.random.default_rng(seed)
    tables = (rng.uniform(size=(n, task.n_states)) < 0.5).astype(np.int8)
    goal, hitch = sample_start(rng, (n,), task)
    from memetic_mj.engine.trials import Engine, _Batch

    batch = _Batch(tables, goal, hitch, task.n_states, cfg.rl)
    if scores is not None:
        batch.job.scores = scores
    Engine(make_backend("kinematic", task), task, n, on_step=on_step).run([batch])
    return tables, batch


@pytest.mark.parametrize("with_scores", [False, True])
def test_the_engine_acts_by_the_vote_on_both_of_its_paths(with_scores):
    """Each decision of a tile-coded trial is the vote of its active memes (seen through the
    general path's on_step hook); the fused kinematic path gives the same trials bit for bit."""
    enc = TileCoding(tilings_n=4)
    n = 200
    scores = np.random.default_rng(9).uniform(size=(n, task_with(enc).n_states)) if with_scores else None
    seen = []
    tables, slow = _tile_trials(enc, scores, on_step=lambda t, ids, st, a: seen.append((ids.copy(), st.copy(), a.copy())))
    for ids, st, a in seen:
        votes = enc.vote_weights(tables[ids[:, None], st], None if scores is None else scores[ids[:, None], st])
        votes = votes.astype(np.float32)  # as the engine holds them
        total = np.zeros(len(ids))
        for q in range(st.shape[1]):
            total += votes[:, q]
        want = np.where(total > 0, 1, np.where(total < 0, 0, tables[ids, st[:, 0]]))
        assert np.array_equal(a, want)
    assert any((np.sign(v.sum(axis=1)) == 0).any() for v in [enc.vote_weights(tables[i[:, None], s], None) for i, s, _ in seen])
    _, fast = _tile_trials(enc, scores)
    for name in ("outcome", "length", "traces"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


# -- the eligibility raises -------------------------------------------------------------------


def _reference_traces(steps, n_states, cfg):
    """Eq. 1-2 literally with several memes a step: decay all, then raise each active meme
    (on entry: each tiling's meme only when it changed)."""
    e, prev = np.zeros(n_states), None
    for memes in steps:
        e *= cfg.decay
        for q, s in enumerate(memes):
            if cfg.mode == "every_step" or prev is None or prev[q] != s:
                e[s] = min(e[s] + cfg.increment, 1.0)
        prev = memes
    return e


@pytest.mark.parametrize("mode", ["every_step", "on_entry"])
def test_every_active_meme_is_raised(mode):
    """Hand case: memes (0, 3) then (0, 4), I = 0.1, delta = 0.5: every step raises both
    tilings' memes; on entry only tiling 1's, which changed."""
    cfg = TraceConfig(increment=0.1, decay=0.5, mode=mode)
    tr = SlotTraces(1, 5, cfg, k=2)
    tr.start(np.array([0]))
    for t, memes in enumerate([(0, 3), (0, 4)]):
        tr.visit(np.array([0]), np.array([t]), np.array([memes]))
    got = tr.final(np.array([0]), np.array([2]))[0]
    want = [0.15 if mode == "every_step" else 0.05, 0, 0, 0.05, 0.1]
    assert np.allclose(got, want)
    assert np.allclose(got, _reference_traces([(0, 3), (0, 4)], 5, cfg))


def test_long_tile_coded_trials_keep_exact_traces():
    """Over trials long enough to renormalize (RENORM_STEPS), the engine's final traces of a
    tile-coded trial are the literal recursion's on the memes it saw."""
    enc = TileCoding(tilings_n=3)
    seen: dict[int, list] = {}

    def hook(t, ids, st, a):
        for i, s in zip(ids.tolist(), st.tolist(), strict=True):
            seen.setdefault(i, []).append(tuple(s))

    tables, batch = _tile_trials(enc, on_step=hook, n=60)
    cfg = Config().rl
    assert max(len(v) for v in seen.values()) > 256
    for i, steps in seen.items():
        assert np.allclose(batch.traces[i], _reference_traces(steps, tables.shape[1], cfg), atol=1e-12)


# -- config, learners, the default ------------------------------------------------------------


def test_the_encoding_section_is_checked():
    assert encoding_from_table({"kind": "tiles", "tilings": 8}) == TileCoding(tilings_n=8)
    assert encoding_from_table({}) == Grid()
    bad = [
        ({"kind": "hexagons"}, "unknown encoding.kind 'hexagons'"),
        ({"kind": "tiles", "tiling": 3}, "unknown key 'encoding.tiling' for kind 'tiles'"),
        ({"kind": "tiles", "tilings": 1}, "encoding.tilings"),
        ({"kind": "tiles", "tilings": 2.5}, "'encoding.tilings' must be int"),
        ({"kind": "nonuniform", "power": 9.0}, "encoding.power"),
        ({"kind": "distance", "bands": 0}, "encoding.bands"),
        ({"kind": "grid", "vote_floor": -1.0}, "encoding.vote_floor"),
    ]
    for table, msg in bad:
        with pytest.raises(ConfigError, match=msg.replace("(", r"\(").replace(".", r"\.")):
            encoding_from_table(table)
    with pytest.raises(ConfigError, match="at most 32767"):
        config_from_dict({"task": {"n_bins": 64}, "encoding": {"kind": "tiles", "tilings": 16}})
    assert set(ENCODINGS) >= {"grid", "nonuniform", "tiles", "distance"}


@pytest.mark.parametrize("learner", ["rl", "ga", "memetic", "sarsa"])
def test_the_grid_named_explicitly_is_the_default_bit_for_bit(learner):
    named = config_from_dict({"encoding": {"kind": "grid"}})
    a = train(learner, Config().validate(), 5, 3, 20)
    b = train(learner, named, 5, 3, 20)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("enc", BUILT_IN[1:], ids=lambda e: e.kind)
@pytest.mark.parametrize("learner", ["rl", "ga", "memetic", "sarsa"])
def test_every_learner_learns_on_every_encoding(learner, enc):
    """Each learner trains on each encoding: its policies have one entry per meme, its visits
    count k memes per decision, and its results do not depend on the engine's pool size."""
    cfg = cfg_with(enc)
    out = train(learner, cfg, 2, 2, 12)
    s = cfg.task.n_states
    assert out["tables"].shape[-1] == s and out["visits"].shape == (2, s)
    decisions = out["length"].sum()
    assert out["visits"].sum() == decisions * cfg.task.memes_per_step
    again = train(learner, cfg, 2, 2, 12, pool_size=5)
    for k in out:
        assert np.array_equal(out[k], again[k]), k


def test_memetic_learning_splices_regions_on_the_encodings_planes():
    """Region splicing and generalization read the encoding's neighbourhood: on tile coding a
    region never crosses from one tiling to another."""
    from memetic_mj.learners.memetic import task_neighbourhood

    task = task_with(TileCoding(tilings_n=2))
    nb = task_neighbourhood(task)
    block = nb // 81
    assert ((block == np.arange(task.n_states) // 81) | (nb < 0)).all()
    cfg = dataclasses.replace(cfg_with(TileCoding(tilings_n=2)), memetic=dataclasses.replace(Config().memetic, splicing="region"))
    out = train("memetic", cfg.validate(), 1, 2, 10)
    assert out["tables"].shape[-1] == task.n_states


def test_config_json_records_only_a_non_default_encoding():
    from memetic_mj.experiments.spec import ExperimentSpec

    assert "encoding" not in ExperimentSpec("rl", "kinematic", 1, 2, 0, Config()).meta()["config"]
    meta = ExperimentSpec("rl", "kinematic", 1, 2, 0, cfg_with(TileCoding(tilings_n=3))).meta()["config"]
    assert meta["encoding"] == {"kind": "tiles", "vote_floor": 0.1, "tilings": 3}
    assert "encoding" not in meta["task"]
    again = config_from_dict({"task": {}, "encoding": meta["encoding"]})
    assert again.task.encoding == TileCoding(tilings_n=3)


# -- a plug-in encoding -------------------------------------------------------------------------

ENC_DOC = Path(__file__).resolve().parent.parent / "docs" / "tutorials" / "own-encoding.md"
ENC_PLUGIN = ENC_DOC.read_text().split("```python\n", 1)[1].split("```", 1)[0]  # the tutorial's encoding, as written there

ENC_STUDY = """
[study]
name = "coarse-fine"

[budgets.trials]
default = 8

[[experiments]]
name = "ml_cf"
learner = "memetic"
budget = "trials"
seed = 0
options = { population = 6 }
config.encoding = { kind = "coarse_fine", coarse = 3 }

[[experiments]]
name = "ga_cf"
learner = "ga"
budget = "trials"
seed = 1
options = { population = 6, fitness_trials = 1 }
config.encoding = { kind = "coarse_fine" }
"""


def _install_encoding(site: Path, value: str = "cf_plugin:CoarseFine", source: str = ENC_PLUGIN) -> None:
    (site / "cf_plugin").mkdir(parents=True)
    (site / "cf_plugin" / "__init__.py").write_text(textwrap.dedent(source))
    info = site / "cf_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cf-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[memetic_mj.encodings]\ncoarse_fine = {value}\n")
    (info / "RECORD").write_text("")


def _cli(site: Path, *args):
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-m", "memetic_mj.cli", *args], capture_output=True, text=True, env=env)


def test_the_tutorials_encoding_is_what_it_says():
    """The tutorial's class, loaded here: two tilings, 16 + 64 memes, the coarse cell and the
    fine cell active together, compiled as in numpy's reference."""
    ns: dict = {}
    exec(compile(ENC_PLUGIN, "own-encoding.md", "exec"), ns)
    enc = ns["CoarseFine"](coarse=4)
    task = task_with(enc)
    assert task.n_states == 16 + 64 and task.memes_per_step == 2
    assert encode(D(10.0), D(-50.0), 3.0, task)[0].tolist() == [2 * 4 + 0, 16 + 4 * 8 + 1]
    h = np.random.default_rng(1).uniform(-2, 2, (2, 500))
    assert np.array_equal(encode(h[0], h[1], 3.0, task), enc.active(h[0], h[1], 3.0, task))


def test_a_plugin_encoding_trains_and_runs_in_a_study_on_worker_processes(tmp_path):
    site = tmp_path / "site"
    _install_encoding(site)
    cfg = tmp_path / "cf.toml"
    cfg.write_text('[encoding]\nkind = "coarse_fine"\ncoarse = 3\n')
    out = tmp_path / "rl"
    r = _cli(site, "train", "rl", "--config", str(cfg), "--runs", "2", "--trials", "5", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"]["encoding"] == {"kind": "coarse_fine", "coarse": 3, "vote_floor": 0.1}
    study = tmp_path / "study.toml"
    study.write_text(ENC_STUDY)
    out = tmp_path / "study"
    r = _cli(
        site, "reproduce", "--study", str(study), "--runs", "3", "--out", str(out), "--no-progress", "--executor", "processes"
    )
    assert r.returncode == 0, r.stderr
    for name, memes in (("ml_cf", 9 + 64), ("ga_cf", 16 + 64)):
        with np.load(out / name / "policies.npz") as p:
            assert p["best"].shape == (3, memes)
        assert (out / name / "policy.png").is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text('[encoding]\nkind = "coarse_fine"\ncoarse = 1\n')
    r = _cli(site, "train", "rl", "--config", str(bad), "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "encoding.coarse must be in [2, 16], got 1" in r.stderr


def test_a_broken_plugin_encoding_is_named_when_asked_for(tmp_path):
    site = tmp_path / "site"
    _install_encoding(site, value="cf_plugin:NOT_THERE")
    cfg = tmp_path / "cf.toml"
    cfg.write_text('[encoding]\nkind = "coarse_fine"\n')
    r = _cli(site, "train", "rl", "--config", str(cfg), "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "encoding 'coarse_fine': the plug-in cf_plugin:NOT_THERE (package cf-plugin) failed to load" in r.stderr
    clash = tmp_path / "clash"
    _install_encoding(clash, source=ENC_PLUGIN.replace('kind: ClassVar[str] = "coarse_fine"', 'kind: ClassVar[str] = "tiles"'))
    r = _cli(clash, "train", "rl", "--config", str(cfg), "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "its kind 'tiles' is empty or already taken" in r.stderr


@pytest.mark.parametrize("learner", ["ga", "memetic"])
def test_the_asynchronous_schedule_votes_with_each_robots_own_scores(learner):
    """Without generations, each robot's next evaluation votes with its scores as they are when
    it starts; its results do not depend on the pool, and the scores do weigh the votes (they give
    other results for memetic learning when their floor changes)."""
    base = cfg_with(TileCoding(tilings_n=3))
    section = dataclasses.replace(getattr(base, learner), schedule="async", population=8)
    cfg = dataclasses.replace(base, **{learner: section}).validate()
    out = train(learner, cfg, 4, 2, 15)
    again = train(learner, cfg, 4, 2, 15, pool_size=3)
    for k in out:
        assert np.array_equal(out[k], again[k]), k
    assert out["visits"].sum() == out["length"].sum() * 3
    if learner == "memetic":
        flat = dataclasses.replace(cfg, task=task_with(TileCoding(tilings_n=3, vote_floor=1.0)))
        other = train(learner, flat, 4, 2, 15)
        assert not np.array_equal(out["length"], other["length"])


def test_a_saved_policy_is_driven_as_its_learner_acts_on_it(tmp_path):
    """render and transfer drive a saved run's best table with the votes its learner acts on:
    RL's and memetic learning's scores, SARSA's Q(right) - Q(left), the GA's equal votes; and
    a transfer job's trials are exactly run_trials' with those votes."""
    from memetic_mj.learners import best_policies
    from memetic_mj.tools.render import load_policy

    enc = TileCoding(tilings_n=3)
    cfg = cfg_with(enc)
    for learner in ("rl", "memetic", "ga", "sarsa"):
        out = train(learner, cfg, 1, 2, 6)
        tables, votes = best_policies(cfg.task, learner, out)
        assert np.array_equal(tables, out["best"])
        if learner == "sarsa":
            assert np.array_equal(votes, out["q"][..., 1] - out["q"][..., 0])
        elif learner == "ga":
            assert np.array_equal(votes, 2.0 * out["best"] - 1.0)
        else:
            scores = out["scores"][np.arange(2), out["scores"].sum(axis=2).argmax(axis=1)]
            assert np.allclose(votes, (2.0 * out["best"] - 1.0) * (scores + 0.1))
    assert best_policies(Config().task, "rl", train("rl", Config().validate(), 1, 2, 4))[1] is None
    # a saved folder: render's policy carries run 1's votes
    from memetic_mj.experiments.experiment import save_experiment
    from memetic_mj.experiments.spec import ExperimentSpec

    spec = ExperimentSpec("rl", "kinematic", 2, 6, 1, cfg).validate()
    out = train("rl", cfg, 1, 2, 6)
    save_experiment(tmp_path / "rl", spec, out)
    table, votes, task, _, _ = load_policy(str(tmp_path / "rl"), 1, None, np.random.default_rng(0))
    assert task.encoding == enc and np.array_equal(table, out["best"][1])
    assert np.allclose(votes, best_policies(cfg.task, "rl", out)[1][1])


def test_the_environments_observe_an_encodings_memes():
    """Gymnasium's discrete observation is the encoding's meme (Discrete(S)), or its k memes
    (MultiDiscrete); dm_env's state_index is the meme of a one-tiling angle encoding, and a
    clear error where two angles cannot give it."""
    from memetic_mj.envs.gym_env import TruckTrailerEnv
    from memetic_mj.rig.dmc import TrailerBacking

    for enc, space in ((NonUniformGrid(), "Discrete"), (TileCoding(tilings_n=3), "MultiDiscrete")):
        task = task_with(enc)
        env = TruckTrailerEnv(config=task, discrete_obs=True)
        obs, _ = env.reset(seed=1)
        assert type(env.observation_space).__name__ == space and env.observation_space.contains(obs)
        _, h, g, d = env.rigs.observe(np.arange(1))
        want = encode(h, g, d, task)[0]
        assert np.array_equal(np.atleast_1d(obs), want)
        obs, *_ = env.step(0)
        assert env.observation_space.contains(obs)
    t = TrailerBacking(task_with(NonUniformGrid()))
    o = {"hitch_angle": np.float64(0.05), "goal_angle": np.float64(-0.3)}
    assert t.state_index(o) == int(encode(0.05, -0.3, 0.0, task_with(NonUniformGrid()))[0, 0])
    with pytest.raises(ValueError, match="cuts the distance to the goal"):
        TrailerBacking(task_with(DistanceGrid())).state_index(o)
