"""``memetic-mj bench``: the project's performance figures, measured side by side on this machine.

* kinematic engine: robot-control-steps/s at N = 5,000 rigs (100 runs x 50 robots), one trial each;
* MuJoCo: physics steps/s of the closed-loop streaming engine over a stream of trials (random
  tables; a rig whose trial ends is reset and starts the next at once) for a fixed number of
  control steps, of ``Batch.step`` open loop on the same model, rigs and thread count (no Python
  between substeps: the machine's limit), and of a plain dm-control ``env.step`` loop, with 1
  and 2 threads (closed over open: the median of 5 repeats' ratios, each timed inside itself);
  also one batch of one trial per rig, which ends waiting for its slowest rig;
* trials/s of each registered learner on each backend (short runs), on the streaming engine and
  on the lockstep schedule of a batch engine (every run waits for the slowest trial of all); also
  each asynchronous experiment of the paper's study beside its generational twin there (the
  same config but for the schedule: ``memetic_async`` and ``memetic``, ``ga_k1_async_matched``
  and ``ga_k1``), and the first's trials/s over the second's, at those short budgets and at
  the study's 100 runs (50 trials per robot);
* the processes executor's speed-up over one process for a 100-run x 50-generation kinematic
  memetic experiment (2 workers);
* a chunk of the MuJoCo study (memetic learning, 2 runs of 50 robots) alone and two side by side:
  the rates ``plan`` projects MuJoCo studies with;
* peak memory of a 100-run x 50-robot MuJoCo batch.

Timings are wall-clock, best of ``repeats``; nothing here is asserted by a test.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import resource
import time

import numpy as np

from memetic_mj.learners import POPULATION_LEARNER, REGISTRY, Config


def _best(fn, repeats: int) -> float:
    return max(fn() for _ in range(repeats))


PAIRS = 5
"""Interleaved pairs behind every ratio ``bench`` reports (docs/explanations/performance.md)."""


def paired_ratio(a, b, pairs: int = PAIRS) -> dict:
    """The ratio of two rates ``a()`` / ``b()`` measured in interleaved turns, so that the two
    sides of each pair are seconds apart and a drift of the host hits both: pairs alternate
    their order (A B, B A, A B, ...), and the ratio is the median of the per-pair ratios, with
    their range. Each side's best rate over the pairs comes beside it."""
    ratios, best_a, best_b = [], 0.0, 0.0
    for i in range(pairs):
        if i % 2 == 0:
            ra = a()
            rb = b()
        else:
            rb = b()
            ra = a()
        ratios.append(ra / rb)
        best_a, best_b = max(best_a, ra), max(best_b, rb)
    return {
        "median": float(np.median(ratios)),
        "low": float(min(ratios)),
        "high": float(max(ratios)),
        "pairs": pairs,
        "ratios": [float(x) for x in ratios],
        "best_a": best_a,
        "best_b": best_b,
    }


def ratio_words(p: dict) -> str:
    """A paired ratio as the report gives it: its median, and its range over the pairs."""
    return f"median of {p['pairs']} interleaved pairs; range {p['low']:.2f}-{p['high']:.2f}"


def kinematic_bare_step_per_s(cfg: Config, n: int, repeats: int, steps: int = 50) -> float:
    """Robot-control-steps/s of the bare compiled step and observation on ``n`` kinematic rigs
    (``observe_states`` then ``step_actions`` with fixed random actions, all rigs every step, no
    engine, no learner): the ceiling the engine's rate is measured against."""
    from memetic_mj.rig import make_backend
    from memetic_mj.rig.task import sample_start, start_pose

    be = make_backend("kinematic", cfg.task)
    rng = np.random.default_rng(0)
    be.allocate(n)
    ids = np.arange(n, dtype=np.int64)
    actions = rng.integers(0, 2, (steps, n)).astype(np.int64)

    def once():
        g, h = sample_start(rng, (n,), cfg.task)
        be.reset(ids, start_pose(g, h, be.geom, cfg.task))
        t0 = time.perf_counter()
        for t in range(steps):
            be.observe_states(ids)
            be.step_actions(ids, actions[t])
        return n * steps / (time.perf_counter() - t0)

    once()  # compile
    return _best(once, repeats)


def kinematic_steps_per_s(cfg: Config, n: int, repeats: int, variant: str = "compiled", encoding=None) -> float:
    """Robot-control-steps/s of the trials engine on ``n`` kinematic rigs (one trial each of a
    random table, RL traces on). ``variant``: "compiled" (the backend's kernels), "numpy" (the
    same exact step and observation in NumPy), "rk4" (the first wave's NumPy RK4) or "mixed"
    (the compiled kernels on a fleet of 50 builds, every dimension spread by +-30 %, rig i of
    build i % 50). ``encoding``: a meme encoding in place of the paper's grid (the compiled
    kernels; equal votes where it votes)."""
    from memetic_mj.engine.trials import run_trials
    from memetic_mj.learners.base import random_tables
    from memetic_mj.rig import make_backend
    from memetic_mj.rig.task import sample_start

    task = cfg.task if variant != "rk4" else dataclasses.replace(cfg.task, kinematic_integrator="rk4")
    if encoding is not None:
        task = dataclasses.replace(task, encoding=encoding).validate()
    builds = None
    if variant == "mixed":
        from memetic_mj.config import Fleet

        spread = 0.3
        fleet = Fleet(wheelbase_spread=spread, hitch_offset_spread=spread, trailer_length_spread=spread, seed=1)
        task = dataclasses.replace(task, fleet=fleet.validate())
        builds = np.arange(n) % fleet.size
    be = make_backend("kinematic", task)
    if variant == "numpy":
        be.exact = False  # the NumPy path of the same exact step
    rng = np.random.default_rng(0)

    def once():
        tables = random_tables(rng, (n, task.n_states))
        g, h = sample_start(rng, (n,), cfg.task)
        t0 = time.perf_counter()
        res = run_trials(be, tables, g, h, task, cfg.rl, builds=builds)
        return res.length.sum() / (time.perf_counter() - t0)

    return _best(once, repeats)


def _closed_loop(mj, cfg: Config, n: int, control_steps: int, beside: bool) -> tuple[float, float, float]:
    """Physics steps/s of the closed loop on ``n`` rigs of ``mj``, of the Batch.step calls inside
    it (the same physics, open loop: no Python between substeps), and the share of rig slots
    driving. ``beside``: the engine's Python for finished trials runs beside the physics (the
    default), or before it."""
    from memetic_mj.engine.random_client import RandomTableStream
    from memetic_mj.engine.trials import Engine

    eng = Engine(mj, cfg.task, n, beside=beside)
    mj.physics_s = 0.0
    t0 = time.perf_counter()
    stats = eng.run([RandomTableStream(cfg, n, np.random.default_rng(1))], max_control_steps=control_steps)
    wall = time.perf_counter() - t0
    steps = stats.rig_steps * mj.layout.nsub
    return steps / wall, steps / mj.physics_s, stats.rig_steps / (n * control_steps)


def mujoco_steps_per_s(cfg: Config, n: int, threads: int, repeats: int, control_steps: int) -> dict:
    import mujoco

    from memetic_mj.engine.trials import run_trials
    from memetic_mj.learners.base import random_tables
    from memetic_mj.rig.mujoco_backend import MujocoBackend
    from memetic_mj.rig.task import sample_start, start_pose

    mj = MujocoBackend(cfg.task, threads=threads)
    nsub = mj.layout.nsub
    rng = np.random.default_rng(0)
    tables = random_tables(rng, (n, cfg.task.n_states))
    g, h = sample_start(rng, (n,), cfg.task)

    def closed(beside: bool = True):
        return _closed_loop(mj, cfg, n, control_steps, beside)

    def one_batch():
        t0 = time.perf_counter()
        res = run_trials(mj, tables, g, h, cfg.task, cfg.rl)
        return res.length.sum() * nsub / (time.perf_counter() - t0)

    def open_straight(k_steps: int = 30):
        mj.allocate(n)
        mj.reset(np.arange(n), start_pose(g, h, mj.geom, cfg.task))
        t0 = time.perf_counter()
        mj.batch.step(nstep=k_steps * nsub, stage=mujoco.mjtStage.mjSTAGE_VEL)
        return n * k_steps * nsub / (time.perf_counter() - t0)

    runs, first = [], []
    for _ in range(repeats):  # in turns, so that the host's load moves both alike
        runs.append(closed())
        first.append(closed(beside=False))
    best = max(runs)  # the repeat with the fastest closed loop, its physics timed inside it
    ratios = sorted(c / o for c, o, _ in runs)  # each repeat's closed loop over its own physics
    ratios_first = sorted(c / o for c, o, _ in first)
    return {
        "closed_loop": best[0],
        "open_loop": best[1],
        "slot_utilization": best[2],
        "closed_over_open_median": float(np.median(ratios)),
        "closed_over_open_repeats": ratios,
        "closed_loop_python_first": max(first)[0],
        "closed_over_open_python_first_median": float(np.median(ratios_first)),
        "closed_over_open_python_first_repeats": ratios_first,
        "open_loop_straight": _best(open_straight, repeats),
        "one_batch_closed_loop": _best(one_batch, repeats),
        "rigs": n,
        "control_steps": control_steps,
    }


RIGS = ("truck_trailer.xml", "rig_12p5ms/truck_trailer.xml")
"""The committed 25 ms rig and the 12.5 ms rig it replaced, timed side by side."""


def rig_control_step_us(cfg: Config, repeats: int, rigs: int = 200, control_steps: int = 300) -> dict:
    """Microseconds of one rig's control step in the engine's closed loop on one thread (best of
    ``repeats``; :func:`memetic_mj.experiments.physics_sweep.cost_us_per_step`) for each of
    :data:`RIGS`, and how many times cheaper the 25 ms rig is than the 12.5 ms one."""
    import dataclasses

    from memetic_mj.experiments.physics_sweep import cost_us_per_step

    us = {m: cost_us_per_step(dataclasses.replace(cfg.task, model_path=m), rigs, control_steps, repeats) for m in RIGS}
    return {"us": us, "speedup": us[RIGS[1]] / us[RIGS[0]], "rigs": rigs, "control_steps": control_steps}


def rig_row(rc: dict) -> tuple[str, str]:
    """The bench table's row for :func:`rig_control_step_us`'s result."""
    new, old = (rc["us"][m] for m in RIGS)
    return (
        "a rig's control step, closed loop, 1 thread",
        f"{new:.1f} us on the 25 ms rig, {old:.1f} us on the 12.5 ms rig ({rc['speedup']:.2f}x cheaper)",
    )


def dm_control_steps_per_s(cfg: Config, seconds: float = 3.0) -> float:
    from memetic_mj.rig import dmc

    env = dmc.load(cfg.task, seed=0)
    nsub = int(round(cfg.task.control_period_s / env.physics.timestep()))
    steps, t0 = 0, time.perf_counter()
    ts = env.reset()
    while time.perf_counter() - t0 < seconds:
        if ts.last():
            ts = env.reset()
        ts = env.step(steps % 2)
        steps += 1
    return steps * nsub / (time.perf_counter() - t0)


def learner_trials_per_s(cfg: Config, backend: str, learner: str, runs: int, budget: int, lockstep: bool = False) -> float:
    from memetic_mj.experiments.driver import run_learner
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.rig import make_backend
    from memetic_mj.rng import RunRngs

    spec = ExperimentSpec(learner, backend, runs, budget, 0, cfg).validate()
    be = make_backend(backend, cfg.task)
    t0 = time.perf_counter()
    run_learner(spec, be, RunRngs.from_seed(0, runs), lockstep=lockstep)
    return runs * spec.trials_per_run / (time.perf_counter() - t0)


def _warm_worker(i: int, spec=None) -> int:
    """A worker's first task: load the compiled kernels (numba's cache) and the model, as its
    first chunk would (one run of ``spec``, one trial per robot; without one, a short kinematic
    chunk), then hold the worker a moment so that each worker gets one."""
    from memetic_mj.experiments.context import ExecConfig
    from memetic_mj.experiments.driver import run_chunk
    from memetic_mj.experiments.spec import ExperimentSpec

    if spec is None:
        spec = ExperimentSpec(POPULATION_LEARNER, "kinematic", 1, 2, 0, Config().validate()).validate()
    else:
        spec = dataclasses.replace(spec, runs=1, trials=1)
    run_chunk(spec, 0, 1, ExecConfig(threads=1))  # MuJoCo threads: as the timed chunks run
    time.sleep(0.3)
    return i


def executor_speedup(cfg: Config, runs: int, generations: int, workers: int, repeats: int = 2) -> dict:
    """Trials/s of one process and of ``workers`` processes on the same experiment, best of
    ``repeats`` turns each, and whether their curves are byte-identical; the speed-ups are the
    median of the turns' own ratios (each turn runs the three cases seconds apart, in alternating
    order), with their range.
    ``processes``: long-lived workers, started and warmed once (as ``reproduce``'s shared pool
    is for all its experiments' chunks); ``processes_cold``: a fresh pool per experiment, its
    start-up included (what one ``train --executor processes`` pays)."""
    import tempfile
    from pathlib import Path

    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.execution import WorkerPool
    from memetic_mj.experiments.experiment import train
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners import POPULATION_LEARNER

    spec = ExperimentSpec(POPULATION_LEARNER, "kinematic", runs, generations, 0, cfg).validate()
    trials = runs * spec.population * generations
    out = {"local": 0.0, "processes": 0.0, "processes_cold": 0.0, "repeats": repeats, "generations": generations}
    curves = set()
    proc = ExecConfig("processes", workers)
    with tempfile.TemporaryDirectory() as d, WorkerPool(workers) as pool:
        for f in [pool.submit(_warm_worker, i)[1] for i in range(workers)]:
            f.result()
        cases = (("local", ExecConfig(), None), ("processes", proc, pool), ("processes_cold", proc, None))
        turns = {name: [] for name, _, _ in cases}
        for rep in range(repeats):  # in turns, the order alternating: each turn's three seconds apart
            for name, ex, shared in cases if rep % 2 == 0 else cases[::-1]:
                folder = Path(d) / f"{name}{rep}"
                t0 = time.perf_counter()
                train(spec, folder, RunContext(ex, progress=False, log=lambda m: None, pool=shared))
                rate = trials / (time.perf_counter() - t0)
                out[name] = max(out[name], rate)
                turns[name].append(rate)
                curves.add((folder / "curve.csv").read_bytes())
    out["identical"] = len(curves) == 1
    for key, name in (("speedup", "processes"), ("speedup_cold", "processes_cold")):
        ratios = [p / q for p, q in zip(turns[name], turns["local"], strict=True)]
        out[key] = float(np.median(ratios))
        out[f"{key}_pairs"] = {"median": out[key], "low": min(ratios), "high": max(ratios), "pairs": repeats, "ratios": ratios}
    return out


def executor_overheads(cfg: Config, backend: str, repeats: int = 3, warm_chunks: int = 3) -> dict:
    """What a chunk of the processes executor costs beyond its own work, for ``plan``'s
    projection to many cores, on a chunk of one run and 2 generations (one thread):

    * ``chunk_s``: a chunk on a warm worker (a long-lived one, as ``reproduce``'s shared pool
      keeps) less the same chunk in this process: handing it over and pickling the spec and the
      results (both sides build the chunk's backend and engine);
    * ``worker_start_s``: a fresh worker's first chunk less a warm worker's: spawning the
      process, its imports, numba's cached kernels and the first model;
    * ``backend_build_s``: what every chunk pays to build its backend (on MuJoCo: compiling the
      model), whatever its work, measured in this process.

    Each is the median over ``repeats`` fresh single-worker pools (``warm_chunks`` warm chunks
    each); ``chunk_work_s`` is the chunk's median time in this process."""
    from memetic_mj.experiments.context import ExecConfig
    from memetic_mj.experiments.driver import run_chunk
    from memetic_mj.experiments.execution import WorkerPool
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners import POPULATION_LEARNER
    from memetic_mj.rig import make_backend

    spec = ExperimentSpec(POPULATION_LEARNER, backend, 1, 2, 0, cfg).validate()
    ex = ExecConfig(threads=1)

    def timed(fn) -> float:
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0

    run_chunk(spec, 0, 1, ex)  # this process's own first chunk (imports, kernels) is not the work
    local = float(np.median([timed(lambda: run_chunk(spec, 0, 1, ex)) for _ in range(max(repeats, 3))]))
    first, warm = [], []
    for _ in range(repeats):
        with WorkerPool(1) as pool:
            first.append(timed(lambda: pool.submit(run_chunk, spec, 0, 1, ex)[1].result()))
            warm += [timed(lambda: pool.submit(run_chunk, spec, 0, 1, ex)[1].result()) for _ in range(warm_chunks)]
    w = float(np.median(warm))
    build = float(np.median([timed(lambda: make_backend(backend, cfg.task, threads=1)) for _ in range(max(repeats, 3))]))
    return {
        "chunk_work_s": local,
        "backend_build_s": build,
        "chunk_s": max(w - local, 0.0),
        "worker_start_s": max(float(np.median(first)) - w, 0.0),
        "repeats": repeats,
    }


def _timed_chunk(spec, a: int, b: int) -> tuple[float, int]:
    """Seconds and control steps of runs [a, b) of ``spec`` on one thread (in any process)."""
    from memetic_mj.experiments.context import ExecConfig
    from memetic_mj.experiments.driver import run_chunk

    t0 = time.perf_counter()
    arrays = run_chunk(spec, a, b, ExecConfig(threads=1))
    return time.perf_counter() - t0, int(arrays["length"].sum())


STUDY_WARM_FROM = "results/mujoco"
"""The committed MuJoCo study, whose learned populations (its memetic learning experiment's) the
study chunk starts from."""


def study_chunk_rate(
    cfg: Config, generations: int = 10, repeats: int = 2, chunk_runs: int = 2, warm_from: str | None = STUDY_WARM_FROM
) -> dict:
    """Physics steps/s of a chunk of the MuJoCo study as ``make mujoco`` runs it (memetic
    learning, ``chunk_runs`` runs of the population, one thread): in this process (``one_process``), and
    per worker with two such chunks side by side in two warm workers (``per_worker_of_2``).
    Best of ``repeats`` each. ``plan`` projects MuJoCo studies with these: the closed loop of
    ``mujoco_threads1`` keeps 200 rigs driving, while a study's chunk drives fewer as the
    robots of a generation finish their trials (the engine's per-control-step Python weighs
    more), and two workers share the machine's caches.

    The chunk starts from the learned populations of ``warm_from``'s memetic learning where that
    folder holds it finished (``train --init-from``): most of a 400-trial study's trials come after
    its first generations, with learned tables, longer trials and more of them reaching the goal;
    elsewhere it starts from random tables (``warm_from`` in the result says which)."""
    from pathlib import Path

    from memetic_mj.experiments.execution import WorkerPool
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.tools.plan import substeps

    spec = ExperimentSpec(POPULATION_LEARNER, "mujoco", 2 * chunk_runs, generations, 0, cfg)
    source = Path(warm_from) / POPULATION_LEARNER if warm_from else None
    warm = source.resolve() if source is not None and (source / "policies.npz").is_file() else None
    if warm is not None:
        spec = dataclasses.replace(spec, init_from=str(warm))
    spec = spec.validate().pinned()
    nsub = substeps(spec)
    _timed_chunk(spec, 0, 1)  # this process's first chunk (imports, kernels, the model) is not the work
    one = 0.0
    for _ in range(repeats):
        s, steps = _timed_chunk(spec, 0, chunk_runs)
        one = max(one, steps * nsub / s)
    two = 0.0
    with WorkerPool(2) as pool:
        for f in [pool.submit(_warm_worker, i, spec)[1] for i in range(2)]:
            f.result()
        for _ in range(repeats):
            t0 = time.perf_counter()
            futures = [pool.submit(_timed_chunk, spec, i * chunk_runs, (i + 1) * chunk_runs)[1] for i in range(2)]
            got = [f.result() for f in futures]
            wall = time.perf_counter() - t0
            two = max(two, sum(steps for _, steps in got) * nsub / wall / 2)
    return {
        "one_process": one,
        "per_worker_of_2": two,
        "parallel_efficiency": two / one,
        "rigs": chunk_runs * spec.population,
        "generations": generations,
        "substeps": nsub,
        "repeats": repeats,
        "learner": POPULATION_LEARNER,
        "warm_from": str(source) if warm is not None else None,
    }


def render_frames_per_s(cfg: Config, frames: int = 30, width: int = 640, height: int = 480) -> dict:
    """Frames/s of ``render``'s offscreen frames: both cameras at ``width`` x ``height`` each (one
    1280 x 480 frame), the recorded trail drawn, on whatever GL ``MUJOCO_GL`` names (software EGL
    here), without the overlay text or the encoder; the best of 3 runs of ``frames`` frames."""
    from memetic_mj.rig.frames import FrameMaker
    from memetic_mj.rig.physics import model_layout_geometry

    model = model_layout_geometry(cfg.task)[0]
    maker = FrameMaker(model, width, height, "both")
    try:
        qpos = maker.data.qpos.copy()
        trail = np.zeros((60, 2))
        maker.frame(qpos, trail)  # the context's first frame compiles its shaders

        def once():
            t0 = time.perf_counter()
            for _ in range(frames):
                maker.frame(qpos, trail)
            return frames / (time.perf_counter() - t0)

        best = _best(once, 3)
    finally:
        maker.close()
    return {"frames_per_s": best, "width": width, "height": height, "cameras": 2, "offsamples": int(model.vis.quality.offsamples)}


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def mujoco_batch_memory(cfg: Config, n: int) -> dict:
    from memetic_mj.rig.mujoco_backend import MujocoBackend
    from memetic_mj.rig.task import sample_start, start_pose

    mj = MujocoBackend(cfg.task)
    before = _rss_mb()
    g, h = sample_start(np.random.default_rng(0), (n,), cfg.task)
    mj.allocate(n)
    mj.reset(np.arange(n), start_pose(g, h, mj.geom, cfg.task))
    mj.step(np.arange(n), np.zeros(n))
    after = _rss_mb()
    return {"rss_increase_mb": after - before, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    import mujoco

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
    }


def _async_pairs(cfg: Config) -> list[tuple[str, Config, str, Config]]:
    """(name, config, twin, twin's config) of each asynchronous experiment of the paper's study
    that has a generational twin there: the same learner and config but for the schedule."""
    from memetic_mj.analysis.study import load_study
    from memetic_mj.experiments.reproduce import experiment_specs

    specs = experiment_specs(load_study(), "kinematic", 1, 0, cfg)

    def generational(c: Config) -> Config:
        on = {n: getattr(c, n) for n in ("ga", "memetic") if hasattr(getattr(c, n), "schedule")}
        return dataclasses.replace(c, **{n: dataclasses.replace(v, schedule="generational") for n, v in on.items()})

    pairs = []
    for name, spec in specs.items():
        if spec.schedule == "async":
            gen = generational(spec.config)
            twin = next((n for n, o in specs.items() if o.learner == spec.learner and o.config == gen), None)
            if twin is not None:
                pairs.append((name, spec.config, twin, specs[twin].config))
    return pairs


def async_pairs_trials_per_s(cfg: Config, runs: int, budget: int, repeats: int) -> dict:
    """Trials/s of each asynchronous experiment of the paper's study and of its generational twin
    (:func:`_async_pairs`) on the kinematic backend, ``runs`` runs x ``budget`` trials per robot,
    each side's best of ``repeats`` turns, and the first over the second as the median of the
    ``repeats`` interleaved pairs' ratios (:func:`paired_ratio`)."""
    from memetic_mj.analysis.study import load_study

    learner = {n: e.learner for n, e in load_study().experiments.items()}
    out = {"runs": runs, "trials_per_robot": budget, "trials_per_s": {}, "async_over_generational": {}}
    out["async_over_generational_pairs"] = {}
    for name, c, twin, tc in _async_pairs(cfg):
        for conf in (c, tc):  # warm-up: the first run of a schedule in a process loads its kernels
            learner_trials_per_s(conf, "kinematic", learner[name], 2, 2)
        lrn = learner[name]
        p = paired_ratio(
            lambda c=c, lrn=lrn: learner_trials_per_s(c, "kinematic", lrn, runs, budget),
            lambda tc=tc, lrn=lrn: learner_trials_per_s(tc, "kinematic", lrn, runs, budget),
            repeats,
        )
        out["trials_per_s"].update({name: p["best_a"], twin: p["best_b"]})
        out["async_over_generational"][name] = p["median"]
        out["async_over_generational_pairs"][name] = p
    return out


def _learner_cases(cfg: Config) -> list[tuple[str, object, Config]]:
    """(key, learner, config) of the learners timed: every registered learner with its defaults,
    then each pair of :func:`_async_pairs` (the twin left out where a learner's defaults are it)."""
    from memetic_mj.analysis.study import load_study

    learner = {n: e.learner for n, e in load_study().experiments.items()}
    out = [(name, lrn, cfg) for name, lrn in REGISTRY.items()]
    for name, c, twin, tc in _async_pairs(cfg):
        for key, conf in ((twin, tc), (name, c)):
            if not any(k == key and o == conf for k, _, o in out):
                out.append((key, REGISTRY[learner[name]], conf))
    return out


def bench_encodings() -> list:
    """The meme encodings ``bench`` times beside the paper's grid: every built-in other than the
    grid, at its defaults."""
    from memetic_mj.encoding import BUILTIN

    return [cls() for kind, cls in BUILTIN.items() if kind != "grid"]


def run_bench(cfg: Config, quick: bool = False, log=print) -> dict:
    """Every measurement of ``bench`` (docs/explanations/performance.md), in this order: the
    kinematic engine, the rig, the learners, the executors, rendering and memory."""
    r = {"machine": machine()}
    for part in (_bench_kinematic, _bench_mujoco, _bench_learners, _bench_executors):
        part(r, cfg, quick, log)
    log("render's offscreen frames, both cameras at 640 x 480 ...")
    r["render"] = render_frames_per_s(cfg, 5 if quick else 30)
    log("memory of a 100 x 50 MuJoCo batch ...")
    r["mujoco_batch_5000"] = mujoco_batch_memory(cfg, 5000)
    return r


def _bench_kinematic(r: dict, cfg: Config, quick: bool, log) -> None:
    """The kinematic engine: its speed, beside its NumPy and bare-step forms, a mixed fleet and each encoding."""
    n_kin = 5000
    log("kinematic engine ...")
    kinematic_steps_per_s(cfg, n_kin, 1)  # warm-up: the first run in a process is slower
    # best of 10 short runs (0.05 s each): robust to the bursts of load a shared host has
    r["kinematic_robot_steps_per_s_N5000"] = kinematic_steps_per_s(cfg, n_kin, 10)
    for variant in ("numpy", "rk4"):
        r[f"kinematic_robot_steps_per_s_N5000_{variant}"] = kinematic_steps_per_s(cfg, n_kin, 5, variant)
    r["kinematic_bare_step_per_s_N5000"] = kinematic_bare_step_per_s(cfg, n_kin, 10)
    pairs = 3 if quick else PAIRS
    # each ratio from interleaved pairs, each side of a pair the best of 3 short runs
    p = paired_ratio(lambda: kinematic_steps_per_s(cfg, n_kin, 3), lambda: kinematic_bare_step_per_s(cfg, n_kin, 3), pairs)
    r["kinematic_engine_over_bare_step"], r["kinematic_engine_over_bare_step_pairs"] = p["median"], p
    r["kinematic_robot_steps_per_s_N5000_mixed_fleet"] = kinematic_steps_per_s(cfg, n_kin, 10, "mixed")
    log("kinematic engine under each meme encoding, beside the paper's grid ...")
    r["encoding_over_grid"], r["encoding_over_grid_pairs"] = {}, {}
    for enc in bench_encodings():
        kinematic_steps_per_s(cfg, n_kin, 1, encoding=enc)  # its kernels' first call compiles
        r[f"kinematic_robot_steps_per_s_N5000_{enc.kind}"] = kinematic_steps_per_s(cfg, n_kin, 10, encoding=enc)
        p = paired_ratio(
            lambda enc=enc: kinematic_steps_per_s(cfg, n_kin, 3, encoding=enc),
            lambda: kinematic_steps_per_s(cfg, n_kin, 3),
            pairs,
        )
        r["encoding_over_grid"][enc.kind], r["encoding_over_grid_pairs"][enc.kind] = p["median"], p
    p = paired_ratio(lambda: kinematic_steps_per_s(cfg, n_kin, 3, "mixed"), lambda: kinematic_steps_per_s(cfg, n_kin, 3), pairs)
    r["mixed_fleet_over_identical"], r["mixed_fleet_over_identical_pairs"] = p["median"], p


def _bench_mujoco(r: dict, cfg: Config, quick: bool, log) -> None:
    """The rig: closed against open loop on 1 and 2 threads, the control step, dm-control's loop."""
    n_mj, k_mj = (50, 60) if quick else (200, 400)
    for th in (1, 2):
        log(f"MuJoCo batch, {th} thread(s), N={n_mj}, {k_mj} control steps ...")
        # 5 repeats: closed/open is their median, so one noisy repeat does not decide it
        r[f"mujoco_threads{th}"] = mujoco_steps_per_s(cfg, n_mj, th, 2 if quick else 5, k_mj)
        x = r[f"mujoco_threads{th}"]
        x["closed_over_open"] = x["closed_over_open_median"]  # the median of the repeats' ratios
        x["closed_over_open_straight"] = x["closed_loop"] / x["open_loop_straight"]
    log("the 25 ms rig's control step beside the 12.5 ms rig's (closed loop, 1 thread) ...")
    r["mujoco_control_step_us"] = rig_control_step_us(cfg, 2 if quick else 5, *((50, 60) if quick else (200, 300)))
    log("dm-control env.step loop ...")
    r["dm_control_env_step_physics_steps_per_s"] = dm_control_steps_per_s(cfg, 1.0 if quick else 3.0)
    best_closed = max(r["mujoco_threads1"]["closed_loop"], r["mujoco_threads2"]["closed_loop"])
    r["closed_loop_over_dm_control"] = best_closed / r["dm_control_env_step_physics_steps_per_s"]


def _bench_learners(r: dict, cfg: Config, quick: bool, log) -> None:
    """Trials per second per learner (streaming and lockstep), and the asynchronous schedule's speed."""
    reps = 1 if quick else 2
    log("learners, streaming and lockstep; the asynchronous schedule beside the generational ...")
    r["trials_per_s"], r["trials_per_s_lockstep"] = {}, {}
    for backend, runs, budget in (("kinematic", 20, 5), ("mujoco", 4, 2)):
        if quick:
            runs, budget = 2, 2
        for name, lrn, c in _learner_cases(cfg):
            b = max(budget * lrn.curve_block, lrn.trials_per_step(c))
            for key, lock in (("trials_per_s", False), ("trials_per_s_lockstep", True)):
                args = (c, backend, lrn.name, runs, b, lock)
                r[key][f"{name}/{backend}"] = max(learner_trials_per_s(*args) for _ in range(reps))
    tps = r["trials_per_s"]
    r["async_over_generational"] = {
        f"{a}/{be}": tps[f"{a}/{be}"] / tps[f"{g}/{be}"] for a, _, g, _ in _async_pairs(cfg) for be in ("kinematic", "mujoco")
    }
    # the same pairs at the study's run count: at the short budgets above, the end of each
    # fleet clock (a few robots still running) weighs as much as the learning
    runs, budget = (4, 4) if quick else (100, 50)
    log(f"the asynchronous schedule beside the generational, {runs} runs x {budget} trials per robot (kinematic) ...")
    r["async_100_runs_kinematic"] = async_pairs_trials_per_s(cfg, runs, budget, 2 if quick else PAIRS)


def _bench_executors(r: dict, cfg: Config, quick: bool, log) -> None:
    """The processes executor against one process, its overheads, and a MuJoCo study chunk."""
    # 250 generations: a short experiment is dominated by the workers' start-up (about 1-2 s,
    # numba's cached kernels included), which 50 generations (5 s in one process) no longer hide
    log("processes executor vs one process (100 runs x 250 generations, kinematic) ...")
    r["executor_100_runs_kinematic"] = executor_speedup(cfg, 100, 3 if quick else 250, 2, repeats=2 if quick else PAIRS)
    log("the processes executor's start-up and per-chunk costs (for plan's projection to many cores) ...")
    r["executor_overheads"] = {be: executor_overheads(cfg, be, 2 if quick else 3) for be in ("kinematic", "mujoco")}
    log("a chunk of the MuJoCo study, alone and two side by side (for plan's MuJoCo projection) ...")
    r["mujoco_study_chunk"] = study_chunk_rate(cfg, 2 if quick else 10, 1 if quick else 2)


def _pairs(p: dict | None) -> str:
    """``; median of N interleaved pairs; range a-b`` for a ratio's pairs (None, as in a bench
    file from before the pairs: nothing)."""
    return f"; {ratio_words(p)}" if p else ""


def _engine_rows(r: dict) -> list[tuple[str, str]]:
    """The machine, the kinematic engine, its bare step, a mixed fleet and each meme encoding."""
    m = r["machine"]
    rows = [
        ("machine", f"{m['cpu']}, {m['cores']} cores, MuJoCo {m['mujoco']}, NumPy {m['numpy']}"),
        ("kinematic engine, N=5,000", f"{r['kinematic_robot_steps_per_s_N5000']:,.0f} robot-control-steps/s"),
        (
            "same, the rig's exact step and observation in NumPy / the first wave's NumPy RK4",
            f"{r['kinematic_robot_steps_per_s_N5000_numpy']:,.0f} / {r['kinematic_robot_steps_per_s_N5000_rk4']:,.0f}",
        ),
        (
            "the bare compiled step and observation alone, N=5,000",
            f"{r['kinematic_bare_step_per_s_N5000']:,.0f} robot-control-steps/s "
            f"(the engine reaches {r['kinematic_engine_over_bare_step']:.2f} of it"
            f"{_pairs(r.get('kinematic_engine_over_bare_step_pairs'))})",
        ),
        (
            "same, a mixed fleet of 50 builds (+-30 % every dimension)",
            f"{r['kinematic_robot_steps_per_s_N5000_mixed_fleet']:,.0f} robot-control-steps/s "
            f"({r['mixed_fleet_over_identical']:.2f} x the identical fleet{_pairs(r.get('mixed_fleet_over_identical_pairs'))})",
        ),
    ]
    for kind, ratio in r.get("encoding_over_grid", {}).items():
        rows.append(
            (
                f"same, meme encoding {kind}",
                f"{r[f'kinematic_robot_steps_per_s_N5000_{kind}']:,.0f} robot-control-steps/s "
                f"({ratio:.2f} x the paper's grid{_pairs(r['encoding_over_grid_pairs'][kind])})",
            )
        )
    return rows


def _mujoco_rows(r: dict) -> list[tuple[str, str]]:
    """The rig: closed and open loop on 1 and 2 threads, the control step, dm-control's loop."""
    rows = []
    for th in (1, 2):
        x = r[f"mujoco_threads{th}"]
        rows.append(
            (
                f"MuJoCo closed loop, {th} thread(s)",
                f"{x['closed_loop']:,.0f} physics steps/s ({x['closed_over_open']:.3f} of open loop, the median of "
                f"{len(x.get('closed_over_open_repeats', ()))} repeats; "
                f"{x['slot_utilization']:.3f} of slot-steps driving)",
            )
        )
        if "closed_loop_python_first" in x:  # bench.json files from before the Python beside the physics lack it
            rows.append(
                (
                    f"the same, the engine's Python before the physics, {th} thread(s)",
                    f"{x['closed_loop_python_first']:,.0f} physics steps/s "
                    f"({x['closed_over_open_python_first_median']:.3f} of open loop, the median)",
                )
            )
        rows.append((f"MuJoCo Batch.step, same physics, {th} thread(s)", f"{x['open_loop']:,.0f} physics steps/s"))
        rows.append(
            (
                f"MuJoCo Batch.step rolling straight, {th} thread(s)",
                f"{x['open_loop_straight']:,.0f} physics steps/s (closed loop: {x['closed_over_open_straight']:.2f} of it)",
            )
        )
        rows.append(
            (
                f"MuJoCo one batch of one trial per rig, {th} thread(s)",
                f"{x['one_batch_closed_loop']:,.0f} physics steps/s "
                f"({x['one_batch_closed_loop'] / x['open_loop_straight']:.2f} of rolling straight)",
            )
        )
    if r.get("mujoco_control_step_us"):
        rows.append(rig_row(r["mujoco_control_step_us"]))
    rows.append(
        (
            "dm-control env.step loop",
            f"{r['dm_control_env_step_physics_steps_per_s']:,.0f} physics steps/s "
            f"(closed loop is {r['closed_loop_over_dm_control']:.1f}x)",
        )
    )
    return rows


def _trial_rows(r: dict) -> list[tuple[str, str]]:
    """Trials per second per learner, and the asynchronous schedule against the generational."""
    rows = []
    for k, v in r["trials_per_s"].items():
        rows.append((f"{k}", f"{v:,.0f} trials/s (lockstep schedule: {r['trials_per_s_lockstep'][k]:,.0f})"))
    for k, v in r.get("async_over_generational", {}).items():
        rows.append((f"{k}: asynchronous over generational", f"{v:.2f} x the trials/s"))
    a = r.get("async_100_runs_kinematic")
    if a:
        for k, v in a["async_over_generational"].items():
            rows.append(
                (
                    f"{k}/kinematic, {a['runs']} runs x {a['trials_per_robot']} trials per robot",
                    f"{a['trials_per_s'][k]:,.0f} trials/s: {v:.2f} x its generational twin's"
                    f"{_pairs(a.get('async_over_generational_pairs', {}).get(k))}",
                )
            )
    return rows


def _executor_rows(r: dict) -> list[tuple[str, str]]:
    """The processes executor against local, a study chunk, and a chunk's overheads."""
    rows = []
    e = r["executor_100_runs_kinematic"]
    rows.append(
        (
            f"processes (2) vs local, 100 runs x {e['generations']} gen.",
            f"{e['processes']:,.0f} vs {e['local']:,.0f} trials/s = {e['speedup']:.2f}x with long-lived workers"
            f"{_pairs(e.get('speedup_pairs'))}, {e['speedup_cold']:.2f}x with the pool's start-up "
            f"(identical results: {e['identical']})",
        )
    )
    s = r.get("mujoco_study_chunk")
    if s:
        rows.append(
            (
                f"MuJoCo study chunk ({s.get('learner', 'ga')}, {s['rigs']} rigs, {s['generations']} gen."
                f"{' from ' + s['warm_from'] if s.get('warm_from') else ''}, 1 thread)",
                f"{s['one_process']:,.0f} physics steps/s alone, {s['per_worker_of_2']:,.0f} per worker with two side by side "
                f"({s['parallel_efficiency']:.2f})",
            )
        )
    for be, o in r.get("executor_overheads", {}).items():
        rows.append(
            (
                f"processes executor, a {be} chunk beyond its work",
                f"{o['chunk_s']:.3f} s on a warm worker, {o['worker_start_s']:.2f} s more on a fresh one; "
                f"{o['backend_build_s']:.3f} s to build its backend (the chunk in one process: {o['chunk_work_s']:.3f} s)",
            )
        )
    return rows


def _other_rows(r: dict) -> list[tuple[str, str]]:
    """Rendering and the memory of a 5,000-rig batch."""
    rows = []
    if r.get("render"):
        g = r["render"]
        rows.append(
            (
                f"render, both cameras at {g['width']} x {g['height']} ({g['offsamples']}x MSAA)",
                f"{g['frames_per_s']:.1f} frames/s (offscreen, MUJOCO_GL={r['machine'].get('MUJOCO_GL')})",
            )
        )
    mem = r["mujoco_batch_5000"]
    rows.append(("MuJoCo batch of 5,000 rigs", f"+{mem['rss_increase_mb']:.0f} MB RSS (peak {mem['peak_rss_mb']:.0f} MB)"))
    return rows


def format_table(r: dict) -> str:
    """bench's result as the two-column table it prints."""
    rows = _engine_rows(r) + _mujoco_rows(r) + _trial_rows(r) + _executor_rows(r) + _other_rows(r)
    w = max(len(a) for a, _ in rows)
    return "\n".join(f"{a:<{w}}  {b}" for a, b in rows)
