"""Physics regimes on the MuJoCo rig: the MJCF is loaded into a ``mujoco.MjSpec``, the regime's
settings (:class:`~memetic_mj.config.Regime`) are applied to the spec's elements, and the spec is
compiled. The nominal regime compiles the file as it is (``MjModel.from_xml_path``), so results
of the nominal rig do not depend on this module.

- ``friction``: the sliding coefficient (``friction[0]``) of every geom that can collide (the
  tyres and the floor; with the tyres' contact priority theirs is the contact's).
- ``tyre_timeconst_s``: the contact time constant (``solref[0]``) of the same geoms, damping
  ratio kept; refused below twice the physics timestep, where MuJoCo would silently clamp it.
- ``payload_kg``: a body ``payload`` welded to the trailer, a uniform box of that mass (with the
  box's inertia) lying on the trailer bed (or, in a model without ``trailer_bed``, at the
  trailer's centre of mass).
- ``steer_rate_radps``: the steering actuators become PID servos with the same kp and kv and
  ``slewmax``: their setpoint moves toward the command at most that fast (one activation state
  each, the effective setpoint, which starts straight).
- ``speed_mps`` is the task's speed (the backends read it from the task), not a model change.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError, Regime

PAYLOAD_BOX_M = (1.0, 0.5, 0.1)
"""Full sizes (x, y, z) of the payload box on the trailer bed (m)."""
STEER_ACTUATORS = ("steer_left", "steer_right")


def colliding_geoms(spec) -> list:
    """The geoms that take part in contacts (contype or conaffinity set)."""
    return [g for g in spec.geoms if g.contype or g.conaffinity]


def apply_regime(spec, regime: Regime) -> None:
    """Apply the regime's physics settings to ``spec`` in place (see the module's text)."""
    import mujoco

    if regime.friction is not None:
        for g in colliding_geoms(spec):
            g.friction[0] = regime.friction
    if regime.tyre_timeconst_s is not None:
        for g in colliding_geoms(spec):
            g.solref[0] = regime.tyre_timeconst_s
    if regime.payload_kg is not None:
        trailer = spec.body("trailer")
        if trailer is None:
            raise ConfigError("regime.payload_kg: the model has no body 'trailer' to carry it")
        bed = next((g for g in trailer.geoms if g.name == "trailer_bed"), None)
        ax, ay, az = PAYLOAD_BOX_M
        if bed is not None and bed.type == mujoco.mjtGeom.mjGEOM_BOX:
            pos = [bed.pos[0], bed.pos[1], bed.pos[2] + bed.size[2] + az / 2]
        else:
            pos = list(trailer.ipos)
        m = regime.payload_kg
        body = trailer.add_body(name="payload", pos=pos)
        body.explicitinertial = True
        body.mass = m
        body.ipos = [0.0, 0.0, 0.0]
        body.inertia = [m / 12 * (ay**2 + az**2), m / 12 * (ax**2 + az**2), m / 12 * (ax**2 + ay**2)]
        body.add_geom(
            name="payload_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[ax / 2, ay / 2, az / 2],
            contype=0,
            conaffinity=0,
            group=1,
            mass=0.0,
            rgba=[0.85, 0.55, 0.2, 1.0],
        )
    if regime.steer_rate_radps is not None:
        for name in STEER_ACTUATORS:
            a = spec.actuator(name)
            if a is None:
                raise ConfigError(f"regime.steer_rate_radps: the model has no actuator '{name}'")
            kp, kv = float(a.gainprm[0]), float(-a.biasprm[2])
            a.set_to_pid(kp=kp, kv=kv, slewmax=regime.steer_rate_radps, ctrlspec=int(mujoco.mjtCtrlInput.mjINPUT_POS))


def compile_model(path: str | Path, regime: Regime):
    """The model of the MJCF file ``path`` in ``regime``: the file as it is when the regime has
    no physics settings, else through ``MjSpec`` with the settings applied."""
    import mujoco

    from memetic_mj.rig.geometry import load_model

    if not regime.physics_settings():
        return load_model(path)
    model = load_model(path)  # the same checks and messages for a bad file
    dt = float(model.opt.timestep)
    tc = regime.tyre_timeconst_s
    if tc is not None and tc < 2 * dt:
        raise ConfigError(
            f"regime.tyre_timeconst_s ({tc:g} s) must be at least twice the physics timestep ({2 * dt:g} s); "
            "MuJoCo would clamp it"
        )
    spec = mujoco.MjSpec.from_file(str(path))
    apply_regime(spec, regime)
    try:
        return spec.compile()
    except ValueError as exc:
        text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or "compile error"
        raise ConfigError(f"model {path} in regime {regime.label()} does not compile: {text}") from None


def regime_values(model, regime: Regime) -> dict:
    """What the compiled model holds for each of the regime's settings, read back (provenance:
    config.json and the tests)."""
    out: dict[str, float | list[float]] = {}
    if regime.friction is not None or regime.tyre_timeconst_s is not None:
        hit = np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
        if regime.friction is not None:
            out["friction"] = sorted({round(float(v), 9) for v in model.geom_friction[hit, 0]})
        if regime.tyre_timeconst_s is not None:
            out["tyre_timeconst_s"] = sorted({round(float(v), 9) for v in model.geom_solref[hit, 0]})
    if regime.payload_kg is not None:
        out["payload_kg"] = round(float(model.body("payload").mass[0]), 9)
    if regime.steer_rate_radps is not None:
        ids = [model.actuator(n).id for n in STEER_ACTUATORS]
        out["steer_rate_radps"] = sorted({round(float(model.actuator_dynprm[i, 1]), 9) for i in ids})
    return out


def apply_build(spec, base, build) -> None:
    """Give the rig of ``spec`` (whose geometry is ``base``, a :class:`~memetic_mj.rig.geometry.
    Geometry`) the wheelbase, hitch offset and trailer length of ``build``, in place:

    - wheelbase: the ``front_axle`` site and the truck's child bodies at the front axle (the
      steering knuckles) move to x = wheelbase;
    - hitch offset: the ``hitch`` site and the ``trailer`` body (its origin is the hitch) move
      to x = -offset;
    - trailer length: everything in the trailer's frame (its bodies, sites, geoms and centre of
      mass) is stretched along x by new / old length, and the ``trailer_rear`` site is put the
      model's rear overhang behind the ``trailer_axle`` site.

    Masses and inertias are the model's; every dimension a build does not set is too."""
    import mujoco

    w0, m0, d0 = base.wheelbase_m, base.hitch_offset_m, base.trailer_length_m
    truck, trailer = spec.body("truck"), spec.body("trailer")
    for b in truck.bodies:
        if abs(b.pos[0] - w0) < 1e-9:
            b.pos[0] = build.wheelbase_m
    spec.site("front_axle").pos[0] = build.wheelbase_m
    spec.site("hitch").pos[0] = spec.site("hitch").pos[0] + m0 - build.hitch_offset_m
    trailer.pos[0] = trailer.pos[0] + m0 - build.hitch_offset_m
    k = build.trailer_length_m / d0
    for b in trailer.bodies:
        b.pos[0] *= k
    for s in trailer.sites:
        s.pos[0] *= k
    for g in trailer.geoms:
        g.pos[0] *= k
        if g.type == mujoco.mjtGeom.mjGEOM_BOX:
            g.size[0] *= k
        if np.isfinite(g.fromto[0]):
            g.fromto[0] *= k
            g.fromto[3] *= k
    trailer.ipos[0] *= k
    axle = spec.site("trailer_axle")
    spec.site("trailer_rear").pos[0] = axle.pos[0] - base.rear_overhang_m


def compile_builds(path: str | Path, regime: Regime, base, builds) -> list:
    """One compiled model per build of ``builds`` (:class:`~memetic_mj.rig.geometry.Geometry`
    each; the model's own where it equals ``base``), each in ``regime``."""
    import mujoco

    models = []
    for build in builds:
        spec = mujoco.MjSpec.from_file(str(path))
        apply_build(spec, base, build)
        apply_regime(spec, regime)
        try:
            models.append(spec.compile())
        except ValueError as exc:
            text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or "compile error"
            raise ConfigError(f"model {path} with build {build} does not compile: {text}") from None
    return models
