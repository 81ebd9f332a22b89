"""The benchmark's studies beside its main table: the time-jerk frontier, the constraint ablation, the payload sweep.

Run by :mod:`dualarm_env.evaluation.benchmark` (``--frontier``, ``--ablation``, ``--payload-sweep``);
each writes its own files into ``--out`` (:data:`~dualarm_env.evaluation.bench_output.OWNED_FILES`).

``--frontier``, with the benchmark's main run: the time-jerk trade-off. The scripted planners
``cartesian`` and ``joint`` run with a fixed plan duration T (``duration=T`` [s], the policy names
``cartesian@<T>s``, ``joint@<T>s``, which ``--policies`` also accepts) for every T of
``--frontier-durations`` (default 0.6,0.8,1.0,1.25,1.5,2.0,2.5 s), on the main run's seeds and
payload. Output: ``frontier_episodes.csv`` (the episode columns, plus planner and duration),
``frontier.csv`` and ``time_jerk.md`` (per planner and duration: episodes n, successes, and the
medians over the successful episodes of time_to_success [s], rms_joint_jerk [rad/s^3] and
jerk_ratio; ``time_jerk.md`` also gives them for the main run's policies) and, unless
``--no-plots``, ``time_jerk.png``: left, each main-run policy's successful episodes (time to
success against RMS joint jerk, log scale) with its median marked, and each planner's frontier,
the line through its (median time, median RMS jerk) points labelled with the durations; right, the
same with the jerk ratio, reference lines at 1 (the quintic) and 1.5. A policy below a planner's
line is smoother than that planner at the same speed.

``--ablation``, instead of the main run: every policy with the closed-chain projection on
(``projected`` mode: 12-D both-arm joint rates projected onto the constraint) and off (``free``
mode: the same 12-D command, clipped per joint). ``joint`` plans both arms' quintics as in
``projected`` mode (the policy is built on a ``projected`` env) and the same plan is fed to both
envs; ``random`` draws the same actions in both; learned policies with a 12-D action (trained in
``projected`` or ``free`` mode) run in both modes. Default policies: ``joint``, ``random`` and the
shipped 12-D learned ones. Output: ``ablation.md``/``ablation.csv`` (success, grasp breaks,
peak/mean internal force, final position error, per policy x mode) and ``ablation_episodes.csv``.

``--payload-sweep``, instead of the main run: held-out payloads, with the training ranges
read from the env's defaults (mass U(0.3, 0.5) kg, CoM offset U(-0.02, 0.02)^3 m): a reference
payload inside them (the range's middle mass, CoM offset 0), the masses 0.2, 0.6 and 0.8 kg
(CoM offset 0) and the CoM offsets (0.04, 0, 0) and (0, 0.04, 0) m (middle mass). Output:
``payload.md``/``payload.csv`` (success, grasp breaks, final errors per policy x payload; a column
says whether the payload lies in that policy's training ranges) and ``payload_episodes.csv``.
``--ablation`` and ``--payload-sweep`` may be combined; neither draws plots.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.io import atomic_write_text
from dualarm_env.evaluation.bench_output import fixed_payload, results_header, run_kept
from dualarm_env.evaluation.episodes import BenchmarkError, env_defaults, make_env, resolve_policies
from dualarm_env.evaluation.report import (
    EPISODE_FIELDS,
    FRONTIER_FIELDS,
    METRICS,
    markdown_table,
    summarize,
    summary_fields,
    time_jerk_row,
    time_jerk_table,
    write_csv,
)

__all__ = [
    "ABLATION_METRICS",
    "FRONTIER_DURATIONS",
    "FRONTIER_PLANNERS",
    "PAYLOAD_METRICS",
    "ablation_specs",
    "com_offset_ignored_note",
    "frontier_specs",
    "payload_conditions",
    "run_ablation",
    "run_frontier",
    "run_payload_sweep",
    "write_frontier",
]

FRONTIER_DURATIONS = "0.6,0.8,1.0,1.25,1.5,2.0,2.5"  # [s]
FRONTIER_PLANNERS = ("cartesian", "joint")


# ---------------------------------------------------------------------------------------------
# Frontier: the scripted planners at fixed durations
# ---------------------------------------------------------------------------------------------
def frontier_specs(opts, base_kwargs: dict) -> list[dict]:
    """``<planner>@<T>s`` for every planner and duration, labelled with both (checked before running)."""
    names = [f"{p}@{d:g}s" for p in FRONTIER_PLANNERS for d in opts.frontier_durations]
    specs = resolve_policies(names, opts, base_kwargs)
    for s in specs:
        s["labels"] = {"planner": s["scripted"], "duration": s["duration"]}
    return specs


def run_frontier(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> list[dict]:
    """The planners at every duration on the main run's seeds (frontier_episodes.csv); returns their rows."""
    for s in specs:
        s["payload"] = fixed_payload(opts)
    fields = ("policy", "planner", "duration", *EPISODE_FIELDS[1:])
    records, _, episodes_csv = run_kept(specs, seeds, opts.workers, out, "frontier_episodes", fields, desc="frontier")
    rows = [time_jerk_row([r for r in records if r["policy"] == s["name"]], **s["labels"]) for s in specs]
    result["files"].append(episodes_csv)
    result["frontier"] = rows
    result["frontier_episodes"] = records
    return rows


def write_frontier(rows: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    """frontier.csv and time_jerk.md (printed): the planners' rows, then the main run's policies'."""
    main_records = result["episodes"] or []
    policies = list(dict.fromkeys(r["policy"] for r in main_records))
    main_rows = [time_jerk_row([r for r in main_records if r["policy"] == p], planner=p) for p in policies]
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                "; time-jerk frontier: the planners at fixed plan durations, medians over the "
                "successful episodes (rows without a duration: the main run's policies)",
            ),
            "",
            time_jerk_table(rows + main_rows),
            "",
        ]
    )
    print(text)
    result["files"].append(write_csv(out / "frontier.csv", rows, FRONTIER_FIELDS))
    result["files"].append(atomic_write_text(out / "time_jerk.md", text))


# ---------------------------------------------------------------------------------------------
# Ablation and payload sweep
# ---------------------------------------------------------------------------------------------
def ablation_specs(specs: list[dict], explicit: bool, notes: list[str]) -> list[dict]:
    """Each 12-D-capable policy in projected and free mode."""
    out = []
    for s in specs:
        if s["kind"] == "scripted":
            ok = s["scripted"] in ("joint", "random")
        else:
            ok = s["n_act"] == 12
        if not ok:
            why = (
                f"{s['name']!r} commands a {s['n_act']}-D action ({s['env_kwargs']['action_mode']} mode); "
                "the ablation needs a 12-D both-arm joint-rate command (joint, random, or a policy trained "
                "in projected/free mode)"
            )
            if explicit:
                raise BenchmarkError("--ablation: " + why)
            notes.append("note: ablation skips " + why)
            continue
        for mode in ("projected", "free"):
            kw = {**s["env_kwargs"], "action_mode": mode}
            plan = "projected" if s["kind"] == "scripted" and s["scripted"] == "joint" else mode
            out.append(
                dict(s, key=f"{s['name']}/{mode}", env_kwargs=kw, plan_mode=plan, labels=dict(mode=mode), payload=None)
            )
    if not out:
        raise BenchmarkError(
            "--ablation: none of the policies can run with a 12-D action (use joint, random, "
            "or a policy trained in projected/free mode)"
        )
    return out


ABLATION_METRICS = tuple(
    m for m in METRICS if m[0] in ("peak_internal_force", "mean_internal_force", "final_pos_error", "time_to_success")
)


def run_ablation(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    for s in specs:
        s["payload"] = fixed_payload(opts)
    fields = ("policy", "mode", *EPISODE_FIELDS[1:], "physics_error")
    records, _, episodes_csv = run_kept(specs, seeds, opts.workers, out, "ablation_episodes", fields, desc="ablation")
    rows = []
    for s in specs:
        recs = [r for r in records if r["policy"] == s["name"] and r["mode"] == s["labels"]["mode"]]
        row = summarize(
            recs,
            policy=s["name"],
            mode=s["labels"]["mode"],
            projection="on" if s["labels"]["mode"] == "projected" else "off",
        )
        row["physics_errors"] = sum(r["physics_error"] is not None for r in recs)
        rows.append(row)
    lead = [("policy", "policy"), ("mode", "action mode"), ("projection", "projection")]
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                "; constraint ablation: the same commands with the closed-chain projection on "
                "(projected) and off (free)",
            ),
            "",
            markdown_table(rows, lead, ABLATION_METRICS),
            "",
            "Physics errors (episodes truncated by a MuJoCo warning): "
            + ", ".join(f"{r['policy']}/{r['mode']} {r['physics_errors']}" for r in rows)
            + ".",
            "",
        ]
    )
    print(text)
    row_fields = summary_fields([k for k, _ in lead], ABLATION_METRICS) + ["physics_errors"]
    result["files"] += [
        episodes_csv,
        atomic_write_text(out / "ablation.md", text),
        write_csv(out / "ablation.csv", rows, row_fields),
    ]
    result["ablation"] = rows
    result["ablation_episodes"] = records


def com_offset_ignored_note(offset=(0.04, 0.0, 0.0)) -> str | None:
    """A warning if the env's ``reset(options=dict(com_offset=...))`` does not move the payload's CoM.

    Checked on the simulator: after the reset the object's CoM (``data.xipos``) must sit at its
    body position plus the rotated offset. (MuJoCo skips ``body_ipos`` for bodies compiled with
    ``body_sameframe`` set, which an env that only writes ``body_ipos`` would miss.)
    """
    import mujoco

    env = make_env({}, 10)
    try:
        env.reset(seed=0, options=dict(object_mass=0.4, com_offset=np.asarray(offset, float)))
        u: Any = env.unwrapped
        m, d = u.model, u.data
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        moved = float(np.linalg.norm(d.xipos[b] - d.xpos[b]))
    finally:
        env.close()
    if abs(moved - float(np.linalg.norm(offset))) < 1e-6:
        return None
    return (
        f"the env ignores the CoM offset: after reset(options=dict(com_offset={list(offset)})) the object's "
        f"centre of mass is {moved:.3g} m from its body origin, not {float(np.linalg.norm(offset)):.3g} m "
        "(dualarm_env sets model.body_ipos, but the object body has body_sameframe set, so MuJoCo never "
        "reads it); the CoM-offset payloads below therefore behave like the reference payload"
    )


def payload_conditions() -> list[dict]:
    """The sweep's payloads; training ranges from the env defaults (see the module docstring)."""
    d = env_defaults()
    lo, hi = (float(v) for v in d["object_mass_range"])
    mid = 0.5 * (lo + hi)
    zero = (0.0, 0.0, 0.0)
    conds = [dict(label="reference", mass=mid, com_offset=zero)]
    conds += [dict(label=f"mass {m:g} kg", mass=m, com_offset=zero) for m in (0.2, 0.6, 0.8)]
    conds += [
        dict(label=f"CoM ({c[0]:g}, {c[1]:g}, {c[2]:g}) m", mass=mid, com_offset=c)
        for c in ((0.04, 0.0, 0.0), (0.0, 0.04, 0.0))
    ]
    return conds


PAYLOAD_METRICS = tuple(
    m for m in METRICS if m[0] in ("final_pos_error", "final_rot_error", "time_to_success", "peak_internal_force")
)


def run_payload_sweep(specs: list[dict], seeds: list[int], opts, out: Path, result: dict) -> None:
    conds = payload_conditions()
    com_warning = com_offset_ignored_note()
    if com_warning:
        result["notes"].append("warning: " + com_warning)
        print("warning: " + com_warning, flush=True)
    jobs = []
    for s in specs:
        for c in conds:
            jobs.append(
                {
                    **s,
                    "key": f"{s['name']}/{c['label']}",
                    "payload": {"mass": c["mass"], "com_offset": c["com_offset"]},
                    "labels": {"payload": c["label"]},
                }
            )
    fields = ("policy", "payload", *EPISODE_FIELDS[1:])
    records, _, episodes_csv = run_kept(
        jobs, seeds, opts.workers, out, "payload_episodes", fields, desc="payload sweep"
    )
    rows = []
    for j in jobs:
        recs = [r for r in records if r["policy"] == j["name"] and r["payload"] == j["labels"]["payload"]]
        tr = j["train_ranges"]
        mass, com = j["payload"]["mass"], np.asarray(j["payload"]["com_offset"])
        lo, hi = tr["object_mass_range"]
        inside = lo <= mass <= hi and bool(np.all(np.abs(com) <= tr["com_offset_range"]))
        rows.append(
            summarize(
                recs,
                policy=j["name"],
                payload=j["labels"]["payload"],
                mass=mass,
                com_offset=tuple(float(x) for x in com),
                in_training_range=inside,
            )
        )
    lead = [
        ("policy", "policy"),
        ("payload", "payload"),
        ("mass", "mass [kg]"),
        ("com_offset", "CoM offset [m]"),
        ("in_training_range", "in training range"),
    ]
    d = env_defaults()
    text = "\n".join(
        [
            results_header(
                opts,
                seeds,
                payload=f"payload sweep (training ranges: mass U{tuple(d['object_mass_range'])} kg, "
                f"CoM offset U(+-{d['com_offset_range']})^3 m; every payload gets the same start/goal poses)",
            ),
            "",
            *([f"**Warning**: {com_warning}", ""] if com_warning else []),
            markdown_table(rows, lead, PAYLOAD_METRICS),
            "",
        ]
    )
    print(text)
    result["files"] += [
        episodes_csv,
        atomic_write_text(out / "payload.md", text),
        write_csv(out / "payload.csv", rows, summary_fields([k for k, _ in lead], PAYLOAD_METRICS)),
    ]
    result["payload"] = rows
    result["payload_episodes"] = records
