"""The benchmark's output folder: the files each kind of run owns, the episodes kept as they finish, the header.

Used by :mod:`dualarm_env.evaluation.benchmark`, its studies (:mod:`dualarm_env.evaluation.studies`)
and :mod:`dualarm_env.evaluation.robustness`.

The folder: a run that completes replaces every file its kind of run owns in ``--out``
(:data:`OWNED_FILES`: a main run, with or without ``--frontier`` and plots, owns ``summary.*``,
``episodes*.csv``, ``metrics.png``, ``curves_*.png``, ``frontier*.csv`` and ``time_jerk.*``; an
ablation ``ablation*``; a payload sweep ``payload*``): it removes those it did not write again
(the curves of a policy no longer benchmarked, the plots of an earlier run when this one has
``--no-plots``, an earlier frontier), says so, and ends with ``wrote N files to <folder>``. Every
other file in the folder is left alone, so ``--out results/benchmark`` refreshes the main run's
files and keeps the ablation's and the payload sweep's.

Before the first episode, :func:`check_outputs` refuses an ``--out`` where a folder stands in the
place of one of the run's files. While the episodes run, :func:`run_kept` keeps every finished
episode in ``<stem>.partial.csv`` (rewritten atomically after each finished chunk), so an error or
Ctrl-C leaves them on disk and says how many there are.
"""

from __future__ import annotations

import csv
import datetime as _dt
import sys
from pathlib import Path

from dualarm_env.common.io import atomic_write_text  # noqa: F401  (re-exported for the studies)
from dualarm_env.evaluation.episodes import ENV_ID, run_jobs, safe_name
from dualarm_env.evaluation.report import git_commit, machine, write_csv
from dualarm_env.evaluation.task_choice import bench_env_id, task_kwargs
from dualarm_env.exceptions import OutputError

__all__ = [
    "OWNED_FILES",
    "WALL_TIME_COVERS",
    "check_outputs",
    "finish",
    "fixed_payload",
    "output_names",
    "results_header",
    "run_kept",
    "run_kinds",
    "stale_files",
]

#: What the one wall time a run reports (summary.md's header, the last line) covers.
WALL_TIME_COVERS = "from reading the options to the last file"
#: The files each kind of run owns in --out (glob patterns). A run that completes replaces all of
#: its kind's: those it did not write again (a policy no longer benchmarked, the plots of an
#: earlier run when this one has --no-plots, an earlier --frontier) are removed. Nothing else in
#: the folder is touched: a main run keeps an ablation's files, and the other way round.
OWNED_FILES: dict[str, tuple[str, ...]] = {
    "main": (
        "summary.md",
        "summary.csv",
        "episodes.csv",
        "episodes.partial.csv",
        "metrics.png",
        "curves_*.png",
        "frontier.csv",
        "frontier_episodes.csv",
        "frontier_episodes.partial.csv",
        "time_jerk.md",
        "time_jerk.png",
    ),
    "ablation": ("ablation.md", "ablation.csv", "ablation_episodes.csv", "ablation_episodes.partial.csv"),
    "payload": ("payload.md", "payload.csv", "payload_episodes.csv", "payload_episodes.partial.csv"),
}


def fixed_payload(opts) -> dict | None:
    if opts.mass is None and opts.com_offset is None:
        return None
    return {"mass": opts.mass, "com_offset": opts.com_offset}


def results_header(opts, seeds, extra: str = "", payload: str | None = None, per: str = "policy") -> str:
    date = _dt.datetime.now().isoformat(timespec="seconds")
    if payload is not None:
        pass
    elif opts.mass is not None or opts.com_offset is not None:
        payload = (
            f"fixed payload mass {opts.mass if opts.mass is not None else 'random'} kg, CoM offset "
            f"{list(opts.com_offset) if opts.com_offset is not None else 'random'} m"
        )
    else:
        d = task_kwargs(opts)
        payload = (
            f"random payload (mass U{tuple(d['object_mass_range'])} kg, CoM offset U(+-{d['com_offset_range']})^3 m)"
        )
    env_id = bench_env_id(opts)
    task = "" if env_id != ENV_ID else f", task {opts.task!r}"
    return (
        f"{env_id} benchmark, {date}, commit {git_commit()}, machine: {machine()}; {len(seeds)} episodes per "
        f"{per}{task}, seeds {seeds[0]}..{seeds[-1]} (seed base {opts.seed_base}), "
        f"{payload}{extra}."
    )


# ---------------------------------------------------------------------------------------------
# Output files: checked before the first episode, episodes kept as they finish
# ---------------------------------------------------------------------------------------------
def output_names(opts, specs: list[dict]) -> list[str]:
    """The files this run writes into ``--out``."""
    names = []
    if opts.ablation:
        names += ["ablation.md", "ablation.csv", "ablation_episodes.csv", "ablation_episodes.partial.csv"]
    if opts.payload_sweep:
        names += ["payload.md", "payload.csv", "payload_episodes.csv", "payload_episodes.partial.csv"]
    if not (opts.ablation or opts.payload_sweep):
        names += ["summary.md", "summary.csv", "episodes.csv", "episodes.partial.csv"]
        if not opts.no_plots:
            names += ["metrics.png"] + [f"curves_{safe_name(s['name'])}.png" for s in specs]
        if opts.frontier:
            names += ["frontier.csv", "frontier_episodes.csv", "frontier_episodes.partial.csv", "time_jerk.md"]
            names += [] if opts.no_plots else ["time_jerk.png"]
    return names


def run_kinds(opts) -> list[str]:
    """The kinds of run (:data:`OWNED_FILES` keys) the options ask for."""
    kinds = (["ablation"] if opts.ablation else []) + (["payload"] if opts.payload_sweep else [])
    return kinds or ["main"]


def stale_files(out: Path, kinds: list[str], written: list[Path]) -> list[Path]:
    """Files in ``out`` that the ``kinds`` of run own and this run did not write (never a folder)."""
    keep = {Path(p).name for p in written}
    found = {path for kind in kinds for pattern in OWNED_FILES[kind] for path in out.glob(pattern)}
    return sorted(path for path in found if path.name not in keep and not path.is_dir())


def finish(out: Path, kinds: list[str], result: dict) -> None:
    """Remove what an earlier run of these kinds left and this one did not replace; say where it wrote."""
    for path in stale_files(out, kinds, result["files"]):
        try:
            path.unlink()
        except OSError as exc:
            print(f"warning: cannot remove {path}, left by an earlier run: {exc.strerror or exc}", flush=True)
        else:
            result["removed"].append(path)
    if result["removed"]:
        names = ", ".join(p.name for p in result["removed"])
        print(f"removed {len(result['removed'])} file(s) an earlier run had left in {out}: {names}", flush=True)
    names = ", ".join(Path(p).name for p in result["files"])
    print(
        f"wrote {len(result['files'])} files to {out}: {names}; "
        f"wall time {result['wall_time_s']:.1f} s, {WALL_TIME_COVERS}",
        flush=True,
    )


def check_outputs(out: Path, names: list[str]) -> None:
    """OutputError if a file the run writes cannot be replaced: a folder stands where it goes.

    (Writes are atomic renames, which replace a file or a symbolic link but never a folder; the
    folder itself was checked by :func:`~dualarm_env.common.io.ensure_writable`.)
    """
    for name in names:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            raise OutputError(
                f"--out {str(out)!r} cannot take the results: {str(path)!r} is a folder, "
                f"where the benchmark writes its file {name!r}"
            )


def run_kept(
    specs: list[dict], seeds: list[int], workers: int, out: Path, stem: str, fields, **kw
) -> tuple[list[dict], dict, Path]:
    """:func:`run_jobs`, keeping the finished episodes on disk while it runs.

    After every finished chunk, ``<stem>.partial.csv`` holds every episode finished so far (the
    ``<stem>.csv`` columns); after the run, ``<stem>.csv`` holds them all and the partial file
    is removed. On an error or Ctrl-C the partial file stays, and a note on stderr says how many
    episodes it holds. Returns ``(records, traces, path of <stem>.csv)``.
    """
    partial = out / f"{stem}.partial.csv"
    partial.unlink(missing_ok=True)  # a previous interrupted run's: this run replaces --out's files
    total = len(specs) * len(seeds)

    def keep(records: list[dict]) -> None:
        write_csv(partial, records, fields)

    def on_disk() -> int:  # what the partial file holds (written atomically: the old rows or the new)
        try:
            with partial.open(newline="") as f:
                return max(sum(1 for _ in csv.reader(f)) - 1, 0)
        except OSError:
            return 0

    try:
        records, traces = run_jobs(specs, seeds, workers, on_progress=keep, **kw)
    except BaseException:
        # counted from the file, not from a counter set after each write: a Ctrl-C between the
        # write and the counter's update would report one chunk fewer than the file holds
        kept = on_disk()
        what = f"{kept} of {total} episodes had finished; they are in {partial}" if kept else "no episode had finished"
        print(f"note: the benchmark stopped before its end: {what}", file=sys.stderr, flush=True)
        raise
    path = write_csv(out / f"{stem}.csv", records, fields)
    partial.unlink(missing_ok=True)
    return records, traces, path
