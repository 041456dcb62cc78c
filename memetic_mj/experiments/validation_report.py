"""``VALIDATION.md``: the validation's numbers as tables, against their bounds.

Written by ``memetic-mj validate`` beside ``validation.json`` (and from any ``validation.json``
by :func:`write_report`), so that a reader sees which bound each number keeps without reading
JSON: the rig's fidelity, the RL curve difference, the physics sweep's frontier and every
learner's curve equivalence.
"""

from __future__ import annotations

from pathlib import Path

from memetic_mj.experiments.physics_sweep import BOUNDS
from memetic_mj.report import Doc, Report

# validation.json key: (label, key in BOUNDS)
METRICS = {
    "horizon_hitch_rms_deg": ("hitch angle RMS at the horizon (deg)", "hitch_rms_deg"),
    "horizon_goal_rms_deg": ("goal angle RMS at the horizon (deg)", "goal_rms_deg"),
    "horizon_rear_err_rel": ("trailer-rear error / path", "rear_err_rel"),
    "success_rate_diff_pp_mean": ("success-rate difference, mean (pp)", "diff_pp_mean"),
    "success_rate_diff_pp_max": ("success-rate difference, max (pp)", "diff_pp_max"),
    "diverged_trials_mujoco": ("diverged MuJoCo trials", "diverged"),
}
AXIS = {"trials_per_robot": "trials per robot", "generation": "generation", "fleet_time_s": "s of fleet time"}


def _yes(ok) -> str:
    return "**yes**" if ok else "no"


def _num(v) -> str:
    if isinstance(v, bool) or not isinstance(v, float):
        return str(v)
    return f"{v:.4f}" if abs(v) < 0.1 else f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def _pos(row: dict) -> str:
    at = row["at"]
    at = int(at) if float(at).is_integer() else at
    name = AXIS.get(row["axis"], row["axis"])
    return f"{name} {at}" if row["axis"] == "generation" else f"{at} {name}"


def fidelity_section(result: dict) -> Doc:
    model = result.get("config", {}).get("task", {}).get("model_path", "the rig")
    doc = Doc().heading("The rig against the kinematic model")
    doc.para(
        f"`{model}`. Horizon test: {result['n_states']} closed-loop states, {result['horizon_s']:g} s horizon. "
        f"Success test: {result['n_tables']} tables ({result['n_learned_tables']} learned by RL) x "
        f"{result['n_start_states']} shared start states."
    )
    rig = result.get("provenance", {}).get("rig")
    if rig:
        doc.para(
            f"The rig validated: `{rig['model']}` (SHA-256 `{rig['model_sha256']}`), timestep {rig['timestep_s']:g} s "
            f"({rig['substeps']} substeps per decision), wheel armature {rig['wheel_armature']}, steering kp "
            f"{rig['steer_kp']} kv {rig['steer_kv']}, drive kv {rig['drive_kv']}; memetic-mj "
            f"{result['provenance'].get('memetic_mj_version')}."
        )
        regime = rig.get("regime")
        if regime:
            settings = ", ".join(f"{k} = {v:g}" for k, v in regime.items() if k != "model_holds")
            doc.para(
                f"**Physics regime: {settings}** (the model holds {regime.get('model_holds')}). The kinematic model "
                "has no friction, mass or servo: only a regime speed changes it, so the bounds below say how far the "
                "rig in this regime is from the kinematic model."
            )
    doc.table(
        ["metric", "value", "bound", "within"],
        [
            [label, _num(result[key]), f"<= {BOUNDS[bound]:g}", _yes(result[key] <= BOUNDS[bound])]
            for key, (label, bound) in METRICS.items()
        ],
    )
    if "rl_curve_diff_pp" in result:
        doc.para(
            f"RL learning curves on both backends, same seeds ({result['rl_curve_runs']} runs x "
            f"{result['rl_curve_trials']} trials): mean |difference| **{result['rl_curve_diff_pp']:.2f} pp**."
        )
    return doc


def sweep_section(rows: list[dict]) -> Doc:
    doc = Doc().heading("Physics sweep: cost and fidelity of each variant")
    doc.para(
        "Fidelity at the validation's minimum sizes; cost in µs of one rig's control step on one thread "
        "(best of 3); speed-up over the first row."
    )
    doc.table(
        [
            "variant",
            "substeps",
            "cost (µs/step)",
            "speed-up",
            "hitch RMS (°)",
            "goal RMS (°)",
            "rear err / path",
            "success diff mean / max (pp)",
            "diverged",
            "within every bound",
        ],
        [
            [
                r["variant"],
                r["substeps"],
                f"{r['cost_us_per_step']:.0f}",
                f"{r['speedup']:.2f}",
                f"{r['hitch_rms_deg']:.2f}",
                f"{r['goal_rms_deg']:.2f}",
                f"{r['rear_err_rel']:.4f}",
                f"{r['diff_pp_mean']:.2f} / {r['diff_pp_max']:.1f}",
                r["diverged"],
                _yes(r["passes"]),
            ]
            for r in rows
        ],
    )
    ok = [r for r in rows if r["passes"]]
    if ok:
        best = min(ok, key=lambda r: r["cost_us_per_step"])
        return doc.para(f"Cheapest variant within every bound: **{best['variant']}**, {best['speedup']:.2f}x the first row.")
    return doc.para("No variant keeps every bound.")


def equivalence_section(eq: dict, margin_pp: float) -> Doc:
    doc = Doc().heading("Every learner's curve on both backends")
    doc.para(
        f"Mean paired difference (MuJoCo - kinematic) at the claims' positions; equivalent when its "
        f"90% bootstrap interval lies within +-{margin_pp:g} pp (two one-sided tests)."
    )
    rows, notes = [], []
    for name, e in eq.items():
        if e.get("why"):
            notes.append(f"{name}: not compared ({e['why']}).")
            continue
        outside = []
        for row in e["positions"]:
            if not row["evaluated"]:
                outside.append(_pos(row))
                continue
            lo, hi = row["ci90"]
            rows.append(
                [
                    name,
                    e["runs"],
                    _pos(row),
                    f"{row['mujoco']:.3f}",
                    f"{row['kinematic']:.3f}",
                    f"{row['diff']:+.3f} [{lo:+.3f}, {hi:+.3f}]",
                    _yes(row["equivalent"]),
                ]
            )
        done = [r for r in e["positions"] if r["evaluated"]]
        verdict = f"equivalent at {sum(r['equivalent'] for r in done)} of {len(done)} positions"
        notes.append(f"{name}: {verdict}" + (f"; outside a budget: {', '.join(outside)}." if outside else "."))
    doc.table(["experiment", "runs", "position", "MuJoCo", "kinematic", "difference (90% CI)", "equivalent"], rows)
    return doc.bullets(notes)


def report(result: dict, margin_pp: float = 5.0) -> str:
    return document(result, margin_pp).markdown()


def document(result: dict, margin_pp: float = 5.0) -> Doc:
    """VALIDATION.md as a :class:`~memetic_mj.report.Doc`: the fidelity, the sweep and the curves."""
    doc = Doc("Validation: the MuJoCo rig against the kinematic model")
    doc.para("Written by `memetic-mj validate` from `validation.json`.")
    doc.extend(fidelity_section(result))
    if result.get("physics_sweep"):
        doc.extend(sweep_section(result["physics_sweep"]))
    if result.get("curve_equivalence") is not None:
        doc.extend(equivalence_section(result["curve_equivalence"], margin_pp))
    if "elapsed_s" in result:
        doc.para(f"Elapsed: {result['elapsed_s']:.0f} s.")
    return doc


def write_report(out: Path, result: dict, margin_pp: float = 5.0) -> Path:
    return Report(doc=document(result, margin_pp), md="VALIDATION.md").write(out)[0]
