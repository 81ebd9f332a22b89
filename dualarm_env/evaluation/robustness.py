"""Robustness sweep of ``DualArmCarry-v0``: every policy under each imperfect-robot knob alone and under the realistic preset.

Usage (after ``pip install dualarm-env[train]``; ``python -m dualarm_env.evaluation.robustness`` works the same)::

    dualarm-robustness --out out/robustness                    # joint, cartesian + every shipped policy, 50 episodes
    dualarm-robustness --policies joint,sac_master_lowpass --conditions nominal,action_latency,realistic --out DIR
    dualarm-robustness --episodes 50 --workers 1 --out results/robustness   # in a clone: refresh the committed results

Conditions (``--conditions``, comma separated; default: all, in this order):

* ``nominal``: every knob off (a policy's env arguments as the benchmark builds them);
* one condition per knob of :data:`KNOBS` (``joint_noise_std``, ``joint_bias_std``,
  ``observation_delay``, ``action_latency``, ``actuator_gain_spread``, ``damping_spread``,
  ``object_friction_range``) that the env preset ``realistic`` turns on: that knob alone, at the
  preset's value (read from ``dualarm_env/configs/env/realistic.yaml`` at run time through
  :func:`dualarm_env.common.config.load_env_config`);
* ``realistic``: the whole preset, every key of that file (it also widens the payload ranges,
  ``object_mass_range`` and ``com_offset_range``, beyond the benchmark's default ones).

Policies (``--policies``; default: the scripted ``joint`` and ``cartesian`` and every shipped
learned policy of :func:`dualarm_env.learning.loading.shipped_policies`) resolve as in
``dualarm-benchmark`` (:func:`dualarm_env.evaluation.episodes.resolve_policies`): a learned policy
runs in its training run's env arguments, with the benchmark's task (``default``) and payload
distribution (the env defaults). Each condition copies each policy spec and updates its
``env_kwargs`` with the condition's settings (a knob the policy's own env arguments turned on is
turned off, i.e. set to the env default, in the conditions that do not set it), so the nominal
condition is every knob off and a learned policy otherwise keeps its training arguments
(action smoothing, reward weights, ...). Every policy and condition gets the same seeds
``seed_base + i``, ``i = 0..N-1``.

Output (``--out``, checked writable before any episode runs):

* ``robustness_episodes.csv``: one row per episode, the benchmark's episode record
  (:data:`dualarm_env.evaluation.report.EPISODE_FIELDS`, ``physics_error``, and ``jerk_ratio``,
  ``collided``, ``collision_steps`` when the records have them) with a ``condition`` column;
  while it runs, ``robustness_episodes.partial.csv`` holds the episodes finished so far (removed
  at the end; a run that stops early leaves it, as the benchmark does);
* ``robustness.md`` (also printed) and ``robustness.csv``: a header line (date, git commit,
  machine, episodes, seeds, wall time) and one row per policy x condition: success k/n, success
  rate with its 95% Wilson interval, median time to rest [s] over the successful episodes (the
  env's success time: in tolerance and at rest for ``rest_dwell``, the default ``"rest"``
  criterion), median RMS joint jerk [rad/s^3], median jerk ratio (when recorded), grasp breaks,
  collisions (when recorded) and physics errors; below the table, each condition's settings;
* ``robustness.png``: grouped bars per condition and policy, success rate (95% CI) and median
  time to rest.

Errors (exit code 1, ``error: ...`` on stderr, before any episode runs): an unknown condition
(listing the valid ones), an unknown policy (listing the valid ones), ``--episodes`` < 1,
``--workers`` < 1, ``--seed-base`` < 0, an ``--out`` that cannot take the results. Ctrl-C: 130.

In-process use: :func:`main` (``argv`` list; returns a dict: ``out``, ``files``, ``rows``,
``episodes``, ``jobs``, ``conditions``, ``wall_time_s``); :func:`cli` is the command (returns the
exit code); :func:`conditions` and :func:`condition_specs` build the sweep.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_env.common.cli import run_command
from dualarm_env.common.config import load_env_config
from dualarm_env.common.io import atomic_write_text, ensure_writable
from dualarm_env.envs.carry.params import PARAM_NAMES
from dualarm_env.evaluation.bench_output import check_outputs, results_header, run_kept
from dualarm_env.evaluation.benchmark import SEED_BASE
from dualarm_env.evaluation.episodes import BenchmarkError, env_defaults, resolve_policies
from dualarm_env.evaluation.report import (
    EPISODE_FIELDS,
    fmt_num,
    fmt_rate,
    new_figure,
    save_figure,
    summarize,
    write_csv,
)
from dualarm_env.learning import loading as learned

__all__ = ["KNOBS", "PRESET", "cli", "condition_specs", "conditions", "main", "summary_rows"]

#: The imperfect-robot env arguments, each swept alone.
KNOBS = (
    "joint_noise_std",
    "joint_bias_std",
    "observation_delay",
    "action_latency",
    "actuator_gain_spread",
    "damping_spread",
    "object_friction_range",
)
#: The env preset whose values the knobs take, and whose whole set is the "realistic" condition.
PRESET = "realistic"
PROG = "dualarm-robustness"
STEM = "robustness_episodes"
#: Episode-record columns another module may add; used when the records have them.
OPTIONAL_FIELDS = ("jerk_ratio", "collided", "collision_steps")
DEFAULT_POLICIES = ("joint", "cartesian")


def _plain(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def conditions(preset: str | Path = PRESET) -> dict[str, dict]:
    """Condition name -> env arguments it sets: ``nominal`` ({}), each knob the preset turns on, ``realistic``."""
    values, _ = load_env_config(preset, allowed=set(PARAM_NAMES))
    values = {k: _plain(v) for k, v in values.items()}
    defaults = env_defaults()
    out: dict[str, dict] = {"nominal": {}}
    for k in KNOBS:
        if k in values and _plain(values[k]) != _plain(defaults[k]):
            out[k] = {k: values[k]}
    out["realistic"] = dict(values)
    return out


def condition_specs(specs: list[dict], conds: dict[str, dict]) -> list[dict]:
    """One job spec per policy spec x condition: ``env_kwargs`` updated, a unique key, ``labels``.

    A knob the spec's own ``env_kwargs`` turned on is set back to the env default where the
    condition does not set it (so ``nominal`` has every knob off); everything else the spec
    holds is kept.
    """
    defaults = env_defaults()
    jobs = []
    for s in specs:
        own_knobs = {k: defaults[k] for k in KNOBS if k in s["env_kwargs"] and s["env_kwargs"][k] != defaults[k]}
        for name, settings in conds.items():
            kw = {**s["env_kwargs"], **own_knobs, **settings}
            jobs.append(dict(s, key=f"{s['name']}/{name}", env_kwargs=kw, labels={"condition": name}))
    return jobs


def _settings_text(settings: dict) -> str:
    if not settings:
        return "every knob off"
    return ", ".join(f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in settings.items())


# ---------------------------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------------------------
def _median(values) -> tuple[float | None, int]:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return (statistics.median(v) if v else None), len(v)


def summary_rows(records: list[dict], jobs: list[dict], conds: dict[str, dict]) -> list[dict]:
    """One row per job (policy x condition): success, Wilson CI, medians, grasp breaks, collisions, physics errors."""
    has_ratio = any("jerk_ratio" in r for r in records)
    has_coll = any("collided" in r for r in records)
    rows = []
    for j in jobs:
        cond = j["labels"]["condition"]
        recs = [r for r in records if r["policy"] == j["name"] and r["condition"] == cond]
        s = summarize(recs)
        row: dict[str, Any] = dict(policy=j["name"], condition=cond, settings=_settings_text(conds[cond]))
        for k in ("episodes", "successes", "success_rate", "ci_low", "ci_high"):
            row[k] = s[k]
        row["time_to_rest_median"], row["time_to_rest_n"] = _median(r["time_to_success"] for r in recs if r["success"])
        row["rms_joint_jerk_median"], _ = _median(r["rms_joint_jerk"] for r in recs)
        if has_ratio:
            row["jerk_ratio_median"], _ = _median(r.get("jerk_ratio") for r in recs)
        row["grasp_breaks"] = s["grasp_breaks"]
        if has_coll:
            row["collisions"] = sum(bool(r.get("collided")) for r in recs)
        row["physics_errors"] = sum(r.get("physics_error") is not None for r in recs)
        rows.append(row)
    return rows


def _row_fields(rows: list[dict]) -> list[str]:
    fields = ["policy", "condition", "episodes", "successes", "success_rate", "ci_low", "ci_high"]
    fields += ["time_to_rest_median", "time_to_rest_n", "rms_joint_jerk_median"]
    if rows and "jerk_ratio_median" in rows[0]:
        fields.append("jerk_ratio_median")
    fields.append("grasp_breaks")
    if rows and "collisions" in rows[0]:
        fields.append("collisions")
    return [*fields, "physics_errors", "settings"]


def markdown(rows: list[dict]) -> str:
    """The table of :func:`summary_rows` (medians; ``(n=K)`` when K of the successes had a time)."""
    ratio, coll = bool(rows) and "jerk_ratio_median" in rows[0], bool(rows) and "collisions" in rows[0]
    heads = ["policy", "condition", "success", "success rate [95% CI]", "median time to rest [s]"]
    heads += ["median RMS joint jerk [rad/s^3]"] + (["median jerk ratio"] if ratio else []) + ["grasp breaks"]
    heads += (["collisions"] if coll else []) + ["physics errors"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        t = fmt_num(r["time_to_rest_median"])
        if r["time_to_rest_median"] is not None and r["time_to_rest_n"] != r["successes"]:
            t += f" (n={r['time_to_rest_n']})"
        cells = [r["policy"], r["condition"], f"{r['successes']}/{r['episodes']}", fmt_rate(r), t]
        cells += [fmt_num(r["rms_joint_jerk_median"])] + ([fmt_num(r["jerk_ratio_median"])] if ratio else [])
        cells += [str(r["grasp_breaks"])] + ([str(r["collisions"])] if coll else []) + [str(r["physics_errors"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> Path:
    """Grouped bars per condition (x) and policy (colour): success rate with 95% CI, median time to rest."""
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    pols = list(dict.fromkeys(r["policy"] for r in rows))
    by = {(r["policy"], r["condition"]): r for r in rows}
    fig = new_figure(figsize=(max(9.0, 1.2 * len(conds) * max(1, len(pols)) / 2 + 4), 8))
    x = np.arange(len(conds))
    width = 0.8 / max(1, len(pols))
    for k, (title, ylabel) in enumerate(
        (("Success rate (whiskers: 95% Wilson CI)", "success rate"), ("Median time to rest (successes)", "[s]"))
    ):
        ax = fig.add_subplot(2, 1, k + 1)
        for i, p in enumerate(pols):
            rs = [by[(p, c)] for c in conds]
            pos = x - 0.4 + width * (i + 0.5)
            if k == 0:
                h = np.array([r["success_rate"] or 0.0 for r in rs])
                err = np.array(
                    [
                        [max(hh - r["ci_low"], 0.0) for hh, r in zip(h, rs)],
                        [max(r["ci_high"] - hh, 0.0) for hh, r in zip(h, rs)],
                    ]
                )
                ax.bar(pos, h, width, yerr=err, capsize=3, color=f"C{i % 10}", edgecolor="k", lw=0.5, label=p)
                ax.set_ylim(0, 1.08)
            else:
                h = np.array([np.nan if r["time_to_rest_median"] is None else r["time_to_rest_median"] for r in rs])
                ax.bar(pos, np.nan_to_num(h), width, color=f"C{i % 10}", edgecolor="k", lw=0.5, label=p)
        ax.set_xticks(x)
        ax.set_xticklabels(conds, rotation=25, ha="right", fontsize=9)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8, ncol=len(pols))
    fig.suptitle(
        "DualArmCarry-v0 robustness sweep: each knob alone at its realistic-preset value, and the whole preset",
        fontsize=11,
    )
    return save_figure(fig, path)


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=(__doc__ or "").split("\n")[0],
        epilog="\n\n".join((__doc__ or "").split("\n\n")[1:3]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--policies",
        default=None,
        help="comma-separated: joint, cartesian, random, shipped learned policies ("
        + (", ".join(learned.shipped_policies()) or "none installed")
        + "), or paths to SB3 model zips / run folders (default: joint, cartesian + every shipped one)",
    )
    ap.add_argument("--episodes", type=int, default=50, help="episodes per policy and condition (default: 50)")
    ap.add_argument(
        "--seed-base", type=int, default=SEED_BASE, help=f"episode i uses seed SEED_BASE + i (default: {SEED_BASE})"
    )
    ap.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: os.cpu_count(); 1 = in-process)"
    )
    ap.add_argument(
        "--conditions", default=None, help="comma-separated: nominal, the knobs, realistic (default: all of them)"
    )
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    return ap


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and check the command line; BenchmarkError for a malformed option."""
    opts = _parser().parse_args(argv)
    if opts.episodes < 1:
        raise BenchmarkError(f"--episodes={opts.episodes} is invalid: expected an int >= 1")
    if opts.seed_base < 0:
        raise BenchmarkError(f"--seed-base={opts.seed_base} is invalid: expected an int >= 0")
    if opts.workers is None:
        opts.workers = os.cpu_count() or 1
    if opts.workers < 1:
        raise BenchmarkError(f"--workers={opts.workers} is invalid: expected an int >= 1")
    # the fields resolve_policies and the benchmark's header read: scripted default modes, the default task
    opts.action_mode, opts.task, opts.mass, opts.com_offset = None, "default", None, None
    return opts


def _select(conds: dict[str, dict], arg: str | None) -> dict[str, dict]:
    if arg is None:
        return conds
    chosen: dict[str, dict] = {}
    for raw in arg.split(","):
        name = raw.strip()
        if name not in conds:
            raise BenchmarkError(f"unknown condition {name!r} in --conditions: valid ones are {', '.join(conds)}")
        if name in chosen:
            raise BenchmarkError(f"condition {name!r} is listed twice in --conditions")
        chosen[name] = conds[name]
    return chosen


def main(argv: list[str] | None = None) -> dict:
    """Run the sweep from command-line arguments; return a dict (see the module docstring)."""
    t0 = time.time()
    opts = parse_args(sys.argv[1:] if argv is None else list(argv))
    conds = _select(conditions(), opts.conditions)
    defaults = env_defaults()
    base_kwargs = {
        "task": opts.task,
        "object_mass_range": tuple(defaults["object_mass_range"]),
        "com_offset_range": float(defaults["com_offset_range"]),
    }
    names = opts.policies.split(",") if opts.policies is not None else [*DEFAULT_POLICIES, *learned.shipped_policies()]
    specs = resolve_policies(names, opts, base_kwargs)
    jobs = condition_specs(specs, conds)
    seeds = [opts.seed_base + i for i in range(opts.episodes)]
    out = ensure_writable(opts.out, "--out")  # before any episode: a bad folder fails now
    check_outputs(out, ["robustness.md", "robustness.csv", "robustness.png", f"{STEM}.csv", f"{STEM}.partial.csv"])
    fields = ["policy", "condition", *EPISODE_FIELDS[1:], "physics_error"]
    fields += [f for f in OPTIONAL_FIELDS if f not in fields]
    records, _, episodes_csv = run_kept(jobs, seeds, opts.workers, out, STEM, fields, desc="robustness")
    present = [f for f in fields if f not in OPTIONAL_FIELDS or any(f in r for r in records)]
    if present != fields:  # the optional columns these records do not have: not written as empty ones
        write_csv(episodes_csv, records, present)
    rows = summary_rows(records, jobs, conds)
    wall = time.time() - t0
    _, preset_path = load_env_config(PRESET, allowed=set(PARAM_NAMES))
    d = env_defaults()
    header = results_header(
        opts,
        seeds,
        extra=f"; robustness sweep, the knobs at the values of the env preset {PRESET!r}; "
        f"wall time {wall:.1f} s with {opts.workers} worker(s)",
        per="policy and condition",
        payload=f"random payload (mass U{tuple(d['object_mass_range'])} kg, CoM offset U(+-{d['com_offset_range']})^3 m; "
        f"the realistic condition: the preset's ranges)",
    )
    legend = [f"* `{name}`: {_settings_text(settings)}" for name, settings in conds.items()]
    text = "\n".join(
        [
            header,
            "",
            markdown(rows),
            "",
            f"Conditions (from `{preset_path.name}`; time to rest: the env's success time, in tolerance and at rest):",
            "",
            *legend,
            "",
            "RMS joint jerk and jerk ratio are the benchmark's, of the simulated joint angles (not the observed "
            "ones): under encoder noise the joint planner, whose feedback acts on the joint angles, really "
            "moves the arms more roughly; the other policies' jerk barely changes.",
            "",
        ]
    )
    print(text)
    files = [
        episodes_csv,
        atomic_write_text(out / "robustness.md", text),
        write_csv(out / "robustness.csv", rows, _row_fields(rows)),
        plot(rows, out / "robustness.png"),
    ]
    wall = time.time() - t0
    print(f"Wrote {', '.join(str(p) for p in files)} ({wall:.1f} s)", flush=True)
    return dict(out=out, files=files, rows=rows, episodes=records, jobs=jobs, conditions=conds, wall_time_s=wall)


def cli(argv: list[str] | None = None) -> int:
    """The ``dualarm-robustness`` command: :func:`main`, bad input reported as ``error: ...`` (exit code 1, as the other commands)."""
    return run_command(main, argv)  # Ctrl-C: what had finished is on disk, and said so


if __name__ == "__main__":
    raise SystemExit(cli())
