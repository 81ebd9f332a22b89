"""A sweep's results: every trial's row from its record and run folder, seed statistics per config,
the tables (results.md, summary.csv, trials.csv) and the best config as a training config.

See "Statistics" in :mod:`dualarm_env.sweep.command`'s docstring. No Ray: works on a finished
(or interrupted) sweep folder.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import yaml

from dualarm_env.common.config import load_yaml, parse_yaml
from dualarm_env.common.io import atomic_write_text
from dualarm_env.evaluation.report import mean_std, wilson_interval, write_csv
from dualarm_env.exceptions import DualArmError
from dualarm_env.sweep.spec import SweepSpec, is_num
from dualarm_env.sweep.trials import TrialPoint
from dualarm_env.sweep.worker import TrialPaths, benchmark_row, eval_metrics, eval_rows, read_record

__all__ = [
    "SEED_STATS",
    "TRIAL_FIELDS",
    "collect",
    "fmt_number",
    "results_markdown",
    "summarize_configs",
    "summary_fields",
    "write_best_config",
    "write_results",
]

# ---------------------------------------------------------------------------------------------
# Results: every trial from its run folder, seed statistics per config, the best config
# ---------------------------------------------------------------------------------------------
TRIAL_FIELDS = (
    "key",
    "group",
    "config",
    "env_config",
    "hyperparameters",
    "seed",
    "state",
    "attempts",
    "resumes",
    "timesteps",
    "eval_timesteps",
    "success_rate",
    "mean_reward",
    "std_reward",
    "mean_ep_length",
    "eval_episodes",
    "benchmark_episodes",
    "benchmark_successes",
    "benchmark_success_rate",
    "benchmark_return_mean",
    "benchmark_time_to_success_mean",
    "benchmark_rms_joint_jerk_mean",
    "wall_s",
    "run_dir",
)
#: Per-trial values summarised over seeds: (key, Markdown header).
SEED_STATS = (
    ("success_rate", "success rate"),
    ("mean_reward", "mean reward"),
    ("mean_ep_length", "episode length"),
    ("benchmark_success_rate", "benchmark success rate"),
    ("benchmark_return_mean", "benchmark return"),
    ("benchmark_time_to_success_mean", "benchmark time to success [s]"),
    ("benchmark_rms_joint_jerk_mean", "benchmark RMS joint jerk [rad/s^3]"),
)


def collect(out: Path, expected: list[TrialPoint] | None = None) -> list[dict[str, Any]]:
    """One row per trial from its record and run folder (``expected`` ones never started: state "not started")."""
    out = Path(out)
    records = {r["key"]: r for r in (read_record(p) for p in sorted((out / "trials").glob("*.json"))) if "key" in r}
    for p in expected or []:
        records.setdefault(p.key, dict(p.record(), state="not started"))
    return [_trial_row(out, rec) for _, rec in sorted(records.items())]


def _trial_row(out: Path, rec: dict[str, Any]) -> dict[str, Any]:
    paths = TrialPaths(out, rec["key"])
    row: dict[str, Any] = {k: rec.get(k) for k in ("key", "group", "config", "env_config", "seed", "attempts")}
    state = rec.get("state")
    row.update(state="unfinished" if state in ("running", "stopped") else state, wall_s=rec.get("wall_s"))
    row["run_dir"] = str(paths.run)
    row["hyperparameters"] = json.dumps(rec.get("hyperparameters") or {}, sort_keys=True)
    rows = eval_rows(paths.run / "eval" / "log.csv")
    if rows:
        m = eval_metrics(rows[-1])
        row.update({k: m[k] for k in ("success_rate", "mean_reward", "std_reward", "mean_ep_length")})
        row["eval_timesteps"] = m["timesteps"]
    if (paths.run / "model.zip").is_file():
        from dualarm_env.learning.loading import zip_timesteps

        with contextlib.suppress(DualArmError):  # a trainer still writing it
            row["timesteps"] = zip_timesteps(paths.run / "model.zip")
    cfg = _run_config(paths.run)
    if cfg:
        row["eval_episodes"] = (cfg.get("eval") or {}).get("episodes")
        row["resumes"] = len(cfg.get("resumes") or [])
    bench = benchmark_row(paths.benchmark)
    if bench:
        row.update({f"benchmark_{k}": v for k, v in bench.items()})
    return row


def _run_config(run: Path) -> dict[str, Any] | None:
    if not (run / "config.yaml").is_file():
        return None
    cfg = load_yaml(run / "config.yaml", "run config")
    return cfg if isinstance(cfg, dict) else None


def summarize_configs(rows: list[dict[str, Any]], metric: str) -> list[dict[str, Any]]:
    """Per config (trial group): seed statistics of the finished trials, ranked by the mean of ``metric``."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    out = []
    for members in groups.values():
        done = [r for r in members if r["state"] == "done"]
        first = members[0]
        s: dict[str, Any] = {k: first[k] for k in ("group", "config", "env_config", "hyperparameters")}
        s.update(trials=len(members), seeds=len(done), seed_list=" ".join(str(r["seed"]) for r in done))
        s["timesteps"] = mean_std(_vals(done, "timesteps"))[0]
        for key, _ in SEED_STATS:
            s[f"{key}_mean"], s[f"{key}_std"], s[f"{key}_n"] = mean_std(_vals(done, key))
        _pooled(s, done, "success_rate", "eval_episodes", "eval")
        _pooled(s, done, "benchmark_success_rate", "benchmark_episodes", "benchmark")
        out.append(s)
    out.sort(key=lambda s: (s[f"{metric}_mean"] is None, -(s[f"{metric}_mean"] or 0.0), s["group"]))
    for i, s in enumerate(out, 1):
        s["rank"] = i
    return out


def _vals(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if is_num(r.get(key))]


def _pooled(s: dict[str, Any], done: list[dict[str, Any]], rate: str, episodes: str, prefix: str) -> None:
    """Successes of all seeds over their episodes, with the 95% Wilson interval (None without data)."""
    pairs = [(r[rate], r[episodes]) for r in done if is_num(r.get(rate)) and is_num(r.get(episodes))]
    k = sum(round(p * n) for p, n in pairs)
    n = sum(int(n) for _, n in pairs)
    lo, hi = wilson_interval(k, n) if n else (None, None)
    s.update({f"{prefix}_successes": k if n else None, f"{prefix}_episodes": n or None})
    s.update({f"{prefix}_ci_low": lo, f"{prefix}_ci_high": hi})


def summary_fields() -> list[str]:
    fields = ["rank", "group", "config", "env_config", "hyperparameters", "trials", "seeds", "seed_list", "timesteps"]
    for key, _ in SEED_STATS:
        fields += [f"{key}_mean", f"{key}_std", f"{key}_n"]
    for prefix in ("eval", "benchmark"):
        fields += [f"{prefix}_successes", f"{prefix}_episodes", f"{prefix}_ci_low", f"{prefix}_ci_high"]
    return fields


def fmt_number(x: Any) -> str:
    return "-" if not is_num(x) else f"{x:.4g}"


def _pm(s: dict[str, Any], key: str) -> str:
    m, sd = s[f"{key}_mean"], s[f"{key}_std"]
    return "-" if m is None else fmt_number(m) + ("" if sd is None else f" ± {fmt_number(sd)}")


def _pooled_cell(s: dict[str, Any], prefix: str) -> str:
    if s[f"{prefix}_episodes"] is None:
        return "-"
    return f"{s[f'{prefix}_successes']}/{s[f'{prefix}_episodes']} [{s[f'{prefix}_ci_low']:.2f}, {s[f'{prefix}_ci_high']:.2f}]"


def _hp_cell(text: str) -> str:
    hp = json.loads(text or "{}")
    short = {k: (fmt_number(v) if is_num(v := parse_yaml(t, k)) else t) for k, t in hp.items()}
    return ", ".join(f"{k}={v}" for k, v in short.items()) or "-"


def _stem(x: Any) -> str:
    return Path(x).stem if x else "-"


def results_markdown(summary: list[dict[str, Any]], rows: list[dict[str, Any]], header: str, best: str) -> str:
    bench = any(s["benchmark_episodes"] for s in summary)
    heads = ["rank", "config", "env preset", "hyperparameters", "seeds", "timesteps"]
    heads += ["success rate", "success, pooled [95% CI]", "mean reward", "episode length"]
    if bench:
        heads += ["benchmark success, pooled [95% CI]", "benchmark success rate", "benchmark return"]
        heads += ["benchmark time to success [s]", "benchmark RMS joint jerk [rad/s^3]"]
    legend = (
        "Per config, over its finished seeds: the final evaluation of each (the last row of its eval/log.csv), "
        "mean ± sample std; pooled: the successes of all seeds' final evaluations over their episodes "
        "[95% Wilson interval]"
        + (
            "; benchmark: dualarm-benchmark of each final model on held-out episodes, the same statistics"
            if bench
            else ""
        )
        + "."
    )
    lines = [header, "", legend, "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for s in summary:
        cells = [str(s["rank"]), _stem(s["config"]), _stem(s["env_config"]), _hp_cell(s["hyperparameters"])]
        cells += [f"{s['seeds']}/{s['trials']}", fmt_number(s["timesteps"])]
        cells += [_pm(s, "success_rate"), _pooled_cell(s, "eval"), _pm(s, "mean_reward"), _pm(s, "mean_ep_length")]
        if bench:
            cells += [_pooled_cell(s, "benchmark"), _pm(s, "benchmark_success_rate"), _pm(s, "benchmark_return_mean")]
            cells += [_pm(s, "benchmark_time_to_success_mean"), _pm(s, "benchmark_rms_joint_jerk_mean")]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", best, "", "Trials:", ""]
    heads = [
        "trial",
        "state",
        "attempts",
        "resumes",
        "timesteps",
        "eval at",
        "success rate",
        "mean reward",
        "run folder",
    ]
    lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [r["key"], str(r["state"]), *(_int_cell(r.get(k)) for k in ("attempts", "resumes", "timesteps"))]
        cells += [
            _int_cell(r.get("eval_timesteps")),
            fmt_number(r.get("success_rate")),
            fmt_number(r.get("mean_reward")),
        ]
        lines.append("| " + " | ".join([*cells, f"`{r['run_dir']}`"]) + " |")
    return "\n".join(lines) + "\n"


def _int_cell(x: Any) -> str:
    return "-" if x is None else str(int(x))


def write_best_config(best: dict[str, Any], rows: list[dict[str, Any]], out: Path, metric: str) -> Path | None:
    """The run config of the best config's first finished seed (its config file, the sweep's overrides and
    searched values, its env preset merged into env_kwargs) as a training config; None if none finished."""
    done = [r for r in rows if r["group"] == best["group"] and r["state"] == "done"]
    cfg = _run_config(Path(done[0]["run_dir"])) if done else None
    if not cfg:
        return None
    from dualarm_env.learning.schema import RESERVED_KEYS

    entry = dict(cfg["hyperparams"], **{k: cfg[k] for k in RESERVED_KEYS if k in cfg})
    path = out / f"{cfg['algo']}_best.yaml"
    head = (
        f"# Best config of sweep {out.name} ({out}) by {metric}: {_pm(best, metric)} over {best['seeds']} seed(s),\n"
        f"# from config {cfg.get('config_file')}, env preset {cfg.get('env_config') or 'none'}, "
        f"searched values {_hp_cell(best['hyperparameters'])}.\n"
        f"# Train it: dualarm-train --algo {cfg['algo']} --config {path} --seed 0 "
        "(n_timesteps is what the sweep trained; --total-timesteps for longer).\n"
    )
    body = yaml.safe_dump({cfg["env_id"]: entry}, sort_keys=False, default_flow_style=None, width=100)
    return atomic_write_text(path, head + body)


def write_results(out: Path, spec: SweepSpec, header: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """results.md (returned as text too), summary.csv, trials.csv and the best config, from :func:`collect`'s rows."""
    summary = summarize_configs(rows, spec.metric)
    best_path = None
    if summary and summary[0]["seeds"]:
        best_path = write_best_config(summary[0], rows, out, spec.metric)
    best_line = f"Best: rank 1, {summary[0]['group']}, written to `{best_path}`." if best_path else "Best: none yet."
    text = results_markdown(summary, rows, header, best_line)
    files = [atomic_write_text(out / "results.md", text)]
    files.append(write_csv(out / "summary.csv", summary, summary_fields()))
    files.append(write_csv(out / "trials.csv", rows, TRIAL_FIELDS))
    if best_path:
        files.append(best_path)
    return {"rows": rows, "summary": summary, "best": best_path, "files": files, "text": text}
