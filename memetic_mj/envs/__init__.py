"""Environments for other frameworks. :mod:`.gym_env` holds the Gymnasium ones (the ``[gym]``
extra); :func:`register_envs` registers their ids, and ``import memetic_mj`` calls it when
Gymnasium is installed:

* ``memetic_mj/TruckTrailerBacking-v0`` - the kinematic rig;
* ``memetic_mj/TruckTrailerBackingMujoco-v0`` - the MuJoCo rig.

Both take ``gymnasium.make(id, discrete_obs=True)`` for the 64-state index, and
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` for a native
batched environment.
"""

from __future__ import annotations

ENV_IDS = {"memetic_mj/TruckTrailerBacking-v0": "kinematic", "memetic_mj/TruckTrailerBackingMujoco-v0": "mujoco"}


def register_envs() -> None:
    """Register the Gymnasium ids (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, backend in ENV_IDS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="memetic_mj.envs.gym_env:TruckTrailerEnv",
                vector_entry_point="memetic_mj.envs.gym_env:TruckTrailerVectorEnv",
                kwargs={"backend": backend},
                disable_env_checker=False,
            )
