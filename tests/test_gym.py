"""The Gymnasium environments (the [gym] extra): the API checker, the native vector environment
against single environments on the same seeds, autoreset, rendering."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

gym = pytest.importorskip("gymnasium", reason="the [gym] extra is not installed (make test installs it)")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import memetic_mj  # noqa: E402,F401  (registers the ids)
from memetic_mj.envs.gym_env import TruckTrailerVectorEnv  # noqa: E402

KIN, MJ = "memetic_mj/TruckTrailerBacking-v0", "memetic_mj/TruckTrailerBackingMujoco-v0"


@pytest.mark.parametrize("env_id,kwargs", [(KIN, {}), (KIN, {"discrete_obs": True}), (MJ, {"render_mode": "rgb_array"})])
def test_single_environment_passes_the_checker(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and info["outcome"] == "running"
    assert env.action_space == gym.spaces.Discrete(2)
    if kwargs.get("render_mode"):
        frame = env.render()
        assert frame.shape == (352, 480, 3) and frame.std() > 1  # an image, not a blank
    env.close()


def test_episode_rewards_and_ending():
    env = gym.make(KIN)
    env.reset(seed=0)
    rewards, steps = [], 0
    while True:
        obs, r, term, trunc, info = env.step(0)  # always left: jackknifes
        rewards.append(r)
        steps += 1
        if term or trunc:
            break
    assert term and not trunc and info["outcome"] in ("jackknife", "missed_goal")
    assert rewards[-1] == -1.0 and set(rewards[:-1]) <= {0.0}
    short = gym.make(KIN, config=None).unwrapped
    short.task = short.rigs.task = __import__("dataclasses").replace(short.task, max_steps=3)
    short.reset(seed=1)
    out = [short.step(1) for _ in range(3)]
    assert out[-1][3] and not out[-1][2] and out[-1][1] == 0.0 and out[-1][4]["outcome"] == "capped"


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_vector_env_steps_like_single_envs_on_the_same_seeds(backend):
    n, seed, steps = 3, 10, 120
    env_id = KIN if backend == "kinematic" else MJ
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    assert isinstance(vec, TruckTrailerVectorEnv)  # native, not N copies
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    singles = [gym.make(env_id).unwrapped for _ in range(n)]
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 2, size=(steps, n))
    v_obs, _ = vec.reset(seed=seed)
    s_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert_array_equal(v_obs, np.stack(s_obs))
    ended = np.zeros(n, bool)
    resets = 0
    for k in range(steps):
        v_obs, v_r, v_te, v_tr, _ = vec.step(actions[k])
        for i, e in enumerate(singles):
            if ended[i]:  # NEXT_STEP: this step resets sub-env i
                o, r, te, tr = e.reset()[0], 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, _ = e.step(int(actions[k, i]))
            assert_array_equal(v_obs[i], o)
            assert (v_r[i], v_te[i], v_tr[i]) == (r, te, tr)
        ended = v_te | v_tr
    assert resets > 0  # the comparison went through autoresets


def test_vector_env_rejects_bad_actions():
    vec = TruckTrailerVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError):
        vec.step(np.zeros(2, int))
    vec.reset(seed=0)
    with pytest.raises(ValueError):
        vec.step(np.array([0, 2]))


def test_the_tutorials_q_learning_example_runs(capsys):
    import re
    from pathlib import Path

    readme = (Path(__file__).parent.parent / "docs" / "tutorials" / "own-code.md").read_text()  # the tutorial page
    code = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "make_vec" in b)
    assert "range(20_000)" in code  # shortened below; a changed tutorial must change this test too
    exec(code.replace("range(20_000)", "range(300)"), {})
    assert "success rate" in capsys.readouterr().out
