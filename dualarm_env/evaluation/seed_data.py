"""The data of :mod:`dualarm_env.evaluation.seed_stats`: a benchmark's ``episodes.csv`` read into
per-run, per-episode scores (:data:`METRICS`), runs grouped into configs by their ``_s<seed>``
suffix or by ``--group``, their episode seeds checked to be the same, and score matrices.
"""

from __future__ import annotations

import contextlib
import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dualarm_env.exceptions import InvalidInput

__all__ = [
    "SEED_SUFFIX",
    "REQUIRED_COLUMNS",
    "METRICS",
    "Metric",
    "Config",
    "Records",
    "Scores",
    "read_episodes",
    "group_policies",
    "check_seeds",
    "score_matrix",
]

SEED_SUFFIX = re.compile(r"^(?P<config>.+)_s(?P<seed>\d+)$")
REQUIRED_COLUMNS = ("policy", "seed", "success", "steps", "time_to_success")

Scores = np.ndarray
# policy -> episode seed -> metric name -> score (None: undefined)
Records = dict[str, dict[int, dict[str, float | None]]]


@dataclass(frozen=True)
class Metric:
    """A scored metric: its name, the episodes.csv column it comes from, its direction."""

    name: str
    column: str
    label: str
    higher_is_better: bool
    aggregate: str = "IQM"  # or "mean"


METRICS = (
    # the mean of 0/1 scores is the success rate; their IQM saturates (see the module docstring)
    Metric("success", "success", "success rate", True, "mean"),
    Metric("time_to_rest", "time_to_success", "time to rest [s]", False),
    Metric("jerk_ratio", "jerk_ratio", "jerk ratio", False),
)


@dataclass(frozen=True)
class Config:
    """A config: its runs (policy names, in seed order) and whether it is a single scripted run."""

    name: str
    runs: tuple[str, ...]
    single_run: bool = False


# ---------------------------------------------------------------------------------------------
# Reading episodes.csv
# ---------------------------------------------------------------------------------------------
def _parse_bool(text: str, where: str) -> bool:
    value = text.strip().lower()
    if value in ("true", "1", "1.0"):
        return True
    if value in ("false", "0", "0.0"):
        return False
    raise InvalidInput(f"{where}: expected True or False, got {text!r}")


def _parse_float(text: str, where: str) -> float | None:
    if text.strip() == "":
        return None
    try:
        value = float(text)
    except ValueError:
        raise InvalidInput(f"{where}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise InvalidInput(f"{where}: expected a finite number, got {text!r} (an undefined value is an empty field)")
    return value


def _episode_scores(
    row: dict[str, str], where: str, time_limit: float, dt: float, jerk: bool
) -> dict[str, float | None]:
    """One row's scores: success (1/0), time_to_rest [s] and, when read, jerk_ratio."""
    success = _parse_bool(row["success"], f"{where}, column 'success'")
    if success:
        t = _parse_float(row["time_to_success"], f"{where}, column 'time_to_success'")
        if t is None:
            steps = _parse_float(row["steps"], f"{where}, column 'steps'")
            if steps is None:
                raise InvalidInput(f"{where}: a success with neither time_to_success nor steps")
            t = steps * dt
        if t > time_limit + 1e-9:
            raise InvalidInput(
                f"{where}: time_to_success {t:g} s exceeds --time-limit {time_limit:g} s "
                "(pass the benchmark's episode time limit)"
            )
    else:
        t = time_limit
    scores: dict[str, float | None] = {"success": float(success), "time_to_rest": t}
    if jerk:
        scores["jerk_ratio"] = _parse_float(row["jerk_ratio"], f"{where}, column 'jerk_ratio'")
    return scores


def _read_one(path: Path, records: Records, sources: dict[str, str], time_limit: float, dt: float, jerk: bool) -> None:
    """Add one file's episodes to ``records``; a (policy, seed) seen before must score the same."""
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            columns = reader.fieldnames or []
            missing = [c for c in REQUIRED_COLUMNS + (("jerk_ratio",) if jerk else ()) if c not in columns]
            if missing:
                raise InvalidInput(f"{str(path)!r} has no column {missing[0]!r} (columns: {', '.join(columns)})")
            rows = list(reader)
    except OSError as exc:
        raise InvalidInput(f"cannot read episodes file {str(path)!r}: {exc.strerror or exc}") from exc
    if not rows:
        raise InvalidInput(f"{str(path)!r} holds no episodes")
    for line, row in enumerate(rows, start=2):
        where = f"{str(path)!r} line {line}"
        policy = (row["policy"] or "").strip()
        if not policy:
            raise InvalidInput(f"{where}: empty 'policy'")
        seed = _parse_float(row["seed"], f"{where}, column 'seed'")
        if seed is None or seed != int(seed):
            raise InvalidInput(f"{where}, column 'seed': expected an integer, got {row['seed']!r}")
        scores = _episode_scores(row, where, time_limit, dt, jerk)
        episodes = records.setdefault(policy, {})
        old = episodes.get(int(seed))
        if old is not None and old != scores:
            raise InvalidInput(
                f"policy {policy!r} seed {int(seed)} appears in {sources[policy]!r} and in {where} with different "
                "results: rename one run or --exclude it"
            )
        episodes[int(seed)] = scores
        sources.setdefault(policy, str(path))


def read_episodes(
    paths: Sequence[str | Path], time_limit: float = 5.0, dt: float = 0.02
) -> tuple[Records, list[Metric], list[str]]:
    """Read benchmark ``episodes.csv`` files: ``(records, metrics available, notes)``.

    ``jerk_ratio`` is read only if every file has the column (else a note says which lack it).
    Raises InvalidInput naming the file, line and column of bad input.
    """
    if not paths:
        raise InvalidInput("no episodes.csv file given")
    lacking = []
    for p in paths:
        if not Path(p).is_file():
            raise InvalidInput(f"episodes file {str(p)!r} does not exist or is not a file")
        with contextlib.suppress(OSError), Path(p).open(newline="") as f:
            if "jerk_ratio" not in next(csv.reader(f), []):
                lacking.append(str(p))
    jerk = not lacking
    records: Records = {}
    sources: dict[str, str] = {}
    for p in paths:
        _read_one(Path(p), records, sources, time_limit, dt, jerk)
    notes = [] if jerk else [f"jerk_ratio skipped: no 'jerk_ratio' column in {', '.join(map(repr, lacking))}"]
    return records, [m for m in METRICS if jerk or m.name != "jerk_ratio"], notes


# ---------------------------------------------------------------------------------------------
# Grouping runs into configs, checking their episode seeds
# ---------------------------------------------------------------------------------------------
def _check_names(names: Sequence[str], known: set[str], what: str) -> None:
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InvalidInput(f"{what} {unknown[0]!r} is not in the episodes (policies: {', '.join(sorted(known))})")


def group_policies(
    policies: Sequence[str], groups: Mapping[str, Sequence[str]] | None = None, exclude: Sequence[str] = ()
) -> list[Config]:
    """Configs from policy names, in order of first appearance.

    ``groups`` (``--group``) maps a config name to its runs; the other policies group by
    :data:`SEED_SUFFIX` (runs in seed order) or stand alone as single-run configs. ``exclude``
    names policies or configs to drop.
    """
    groups = dict(groups or {})
    known = set(policies)
    grouped: dict[str, str] = {}
    for name, runs in groups.items():
        _check_names(runs, known, f"--group {name}: policy")
        for run in runs:
            if run in grouped:
                raise InvalidInput(f"policy {run!r} is in --group {grouped[run]} and in --group {name}")
            grouped[run] = name
    members: dict[str, list[tuple[int, str]]] = {name: [] for name in groups}
    kinds = dict.fromkeys(groups, "--group")
    for policy in policies:
        match = SEED_SUFFIX.match(policy)
        if policy in grouped:
            key, order, kind = grouped[policy], groups[grouped[policy]].index(policy), "--group"
        elif match:
            key, order, kind = match["config"], int(match["seed"]), "seeded runs"
        else:
            key, order, kind = policy, 0, "single run"
        if kinds.setdefault(key, kind) != kind:
            raise InvalidInput(
                f"config name {key!r} is both a {kinds[key]} config and a {kind} config ({policy!r}); rename or --group"
            )
        members.setdefault(key, []).append((order, policy))
    single = {k for k, kind in kinds.items() if kind == "single run"}
    configs = [Config(k, tuple(p for _, p in sorted(v)), k in single) for k, v in members.items()]
    _check_names(list(exclude), known | set(members), "--exclude")
    drop = set(exclude)
    configs = [
        Config(c.name, tuple(r for r in c.runs if r not in drop), c.single_run) for c in configs if c.name not in drop
    ]
    return [c for c in configs if c.runs]


def check_seeds(records: Records, configs: Sequence[Config], min_seeds: int = 1) -> list[int]:
    """The episode seeds every run shares (sorted); InvalidInput naming a run whose seeds differ,
    or a config of training seeds with fewer than ``min_seeds`` runs."""
    if not configs:
        raise InvalidInput("no policy left to aggregate (all excluded?)")
    for c in configs:
        if not c.single_run and len(c.runs) < min_seeds:
            raise InvalidInput(
                f"config {c.name!r} has {len(c.runs)} training seed(s) ({', '.join(c.runs)}), fewer than --min-seeds {min_seeds}"
            )
    ref_run = configs[0].runs[0]
    ref = set(records[ref_run])
    for c in configs:
        for run in c.runs:
            seeds = set(records[run])
            if seeds != ref:
                missing, extra = sorted(ref - seeds), sorted(seeds - ref)
                raise InvalidInput(
                    f"run {run!r} (config {c.name!r}) was evaluated on other episode seeds than {ref_run!r}: "
                    f"missing {missing[:5]}{' ...' if len(missing) > 5 else ''}, "
                    f"extra {extra[:5]}{' ...' if len(extra) > 5 else ''} (every run needs the same benchmark seeds)"
                )
    return sorted(ref)


def score_matrix(records: Records, config: Config, metric: Metric, seeds: Sequence[int]) -> tuple[Scores, list[int]]:
    """``(S, tasks)``: ``S[n, m]`` = run n's score on episode seed ``tasks[m]``; columns with an
    undefined entry are dropped, so ``tasks`` is the subset of ``seeds`` kept."""
    values = [[records[run][s][metric.name] for s in seeds] for run in config.runs]
    keep = [m for m, s in enumerate(seeds) if all(row[m] is not None for row in values)]
    matrix = np.array([[row[m] for m in keep] for row in values], dtype=float).reshape(len(values), len(keep))
    return matrix, [seeds[m] for m in keep]
