"""``VALIDATION.md``: the validation's numbers as tables, against their bounds.

Written by ``memetic-mj validate`` beside ``validation.json`` (and from any ``validation.json``
by :func:`write_report`), so that a reader sees which bound each number keeps without reading
JSON: the rig's fidelity, the RL curve difference, the physics sweep's frontier and every
learner's curve equivalence.
"""

from __future__ import annotations

from pathlib import Path

from memetic_mj.results_io import atomic_write_bytes
from memetic_mj.tools.physics_sweep import BOUNDS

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


def fidelity_section(result: dict) -> list[str]:
    model = result.get("config", {}).get("task", {}).get("model_path", "the rig")
    lines = [
        "## The rig against the kinematic model",
        "",
        f"`{model}`. Horizon test: {result['n_states']} closed-loop states, {result['horizon_s']:g} s horizon. "
        f"Success test: {result['n_tables']} tables ({result['n_learned_tables']} learned by RL) x "
        f"{result['n_start_states']} shared start states.",
        "",
    ]
    rig = result.get("provenance", {}).get("rig")
    if rig:
        lines += [
            f"The rig validated: `{rig['model']}` (SHA-256 `{rig['model_sha256']}`), timestep {rig['timestep_s']:g} s "
            f"({rig['substeps']} substeps per decision), wheel armature {rig['wheel_armature']}, steering kp "
            f"{rig['steer_kp']} kv {rig['steer_kv']}, drive kv {rig['drive_kv']}; memetic-mj "
            f"{result['provenance'].get('memetic_mj_version')}.",
            "",
        ]
        regime = rig.get("regime")
        if regime:
            settings = ", ".join(f"{k} = {v:g}" for k, v in regime.items() if k != "model_holds")
            lines += [
                f"**Physics regime: {settings}** (the model holds {regime.get('model_holds')}). The kinematic model "
                "has no friction, mass or servo: only a regime speed changes it, so the bounds below say how far the "
                "rig in this regime is from the kinematic model.",
                "",
            ]
    lines += ["| metric | value | bound | within |", "|---|---|---|---|"]
    for key, (label, bound) in METRICS.items():
        v = result[key]
        lines.append(f"| {label} | {_num(v)} | <= {BOUNDS[bound]:g} | {_yes(v <= BOUNDS[bound])} |")
    if "rl_curve_diff_pp" in result:
        lines += [
            "",
            f"RL learning curves on both backends, same seeds ({result['rl_curve_runs']} runs x "
            f"{result['rl_curve_trials']} trials): mean |difference| **{result['rl_curve_diff_pp']:.2f} pp**.",
        ]
    return lines


def sweep_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Physics sweep: cost and fidelity of each variant",
        "",
        "Fidelity at the validation's minimum sizes; cost in µs of one rig's control step on one thread "
        "(best of 3); speed-up over the first row.",
        "",
        "| variant | substeps | cost (µs/step) | speed-up | hitch RMS (°) | goal RMS (°) | rear err / path "
        "| success diff mean / max (pp) | diverged | within every bound |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['substeps']} | {r['cost_us_per_step']:.0f} | {r['speedup']:.2f} | "
            f"{r['hitch_rms_deg']:.2f} | {r['goal_rms_deg']:.2f} | {r['rear_err_rel']:.4f} | "
            f"{r['diff_pp_mean']:.2f} / {r['diff_pp_max']:.1f} | {r['diverged']} | {_yes(r['passes'])} |"
        )
    ok = [r for r in rows if r["passes"]]
    lines.append("")
    if ok:
        best = min(ok, key=lambda r: r["cost_us_per_step"])
        lines.append(f"Cheapest variant within every bound: **{best['variant']}**, {best['speedup']:.2f}x the first row.")
    else:
        lines.append("No variant keeps every bound.")
    return lines


def equivalence_section(eq: dict, margin_pp: float) -> list[str]:
    lines = [
        "## Every learner's curve on both backends",
        "",
        f"Mean paired difference (MuJoCo - kinematic) at the claims' positions; equivalent when its "
        f"90% bootstrap interval lies within +-{margin_pp:g} pp (two one-sided tests).",
        "",
        "| experiment | runs | position | MuJoCo | kinematic | difference (90% CI) | equivalent |",
        "|---|---|---|---|---|---|---|",
    ]
    notes = []
    for name, e in eq.items():
        if e.get("why"):
            notes.append(f"- {name}: not compared ({e['why']}).")
            continue
        outside = []
        for row in e["positions"]:
            if not row["evaluated"]:
                outside.append(_pos(row))
                continue
            lo, hi = row["ci90"]
            lines.append(
                f"| {name} | {e['runs']} | {_pos(row)} | {row['mujoco']:.3f} | {row['kinematic']:.3f} | "
                f"{row['diff']:+.3f} [{lo:+.3f}, {hi:+.3f}] | {_yes(row['equivalent'])} |"
            )
        done = [r for r in e["positions"] if r["evaluated"]]
        verdict = f"equivalent at {sum(r['equivalent'] for r in done)} of {len(done)} positions"
        notes.append(f"- {name}: {verdict}" + (f"; outside a budget: {', '.join(outside)}." if outside else "."))
    return lines + [""] + notes


def report(result: dict, margin_pp: float = 5.0) -> str:
    lines = ["# Validation: the MuJoCo rig against the kinematic model", ""]
    lines += ["Written by `memetic-mj validate` from `validation.json`.", ""]
    lines += fidelity_section(result)
    if result.get("physics_sweep"):
        lines += [""] + sweep_section(result["physics_sweep"])
    if result.get("curve_equivalence") is not None:
        lines += [""] + equivalence_section(result["curve_equivalence"], margin_pp)
    if "elapsed_s" in result:
        lines += ["", f"Elapsed: {result['elapsed_s']:.0f} s."]
    return "\n".join(lines) + "\n"


def write_report(out: Path, result: dict, margin_pp: float = 5.0) -> Path:
    path = Path(out) / "VALIDATION.md"
    atomic_write_bytes(path, report(result, margin_pp).encode())
    return path
