"""The sweep's driver: Ray (joined or started on 127.0.0.1 only), the Ray Tune run and its progress lines."""

from __future__ import annotations

import argparse
import datetime as _dt
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from dualarm_env.sweep.results import fmt_number
from dualarm_env.sweep.spec import PROG, SweepSpec, is_num
from dualarm_env.sweep.trials import TrialPoint, TrialSettings, n_trials, trial_env_configs
from dualarm_env.sweep.worker import run_trial

__all__ = ["fit", "progress_line", "trial_counts"]

_LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray takes 127.0.0.1 as the node address


# ---------------------------------------------------------------------------------------------
# Driver: Ray, Ray Tune, progress
# ---------------------------------------------------------------------------------------------
def _connect(address: str | None, num_cpus: int | None) -> bool:
    """Join ``address`` or start a local Ray (127.0.0.1 only); True if this call did (and must shut it down).

    A Ray already initialised in this process (an in-process caller's ``ray.init``) is used as it is.
    Trials print nothing to the driver (``log_to_driver=False``): their output is in trials/<trial>.log.
    """
    if address is None and "ray" not in sys.modules:
        os.environ.setdefault(_LOCAL_ONLY_ENV, "0")  # read when Ray is imported
    import ray

    if ray.is_initialized():
        return False
    quiet: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is not None:
        ray.init(address=address, **quiet)
        return True
    if os.environ.get(_LOCAL_ONLY_ENV) != "0":
        print(f"warning: Ray was imported before {PROG} could make it listen on 127.0.0.1 only", file=sys.stderr)
    ray.init(address="local", num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, **quiet)
    return True


def _trial_dirname(trial: Any) -> str:
    """Ray Tune's folder of a trial: the trial's name and Tune's id."""
    return f"{TrialPoint.from_tune(trial.config).key}_{trial.trial_id}"


def _param_space(spec: SweepSpec, settings: TrialSettings) -> dict[str, Any]:
    from ray import tune

    configs, envs = list(settings.algos), trial_env_configs(spec)
    if spec.search == "grid":
        one = lambda xs: xs[0] if len(xs) == 1 else tune.grid_search(xs)
        hp = {k: one(s["choice"]) for k, s in spec.space.items()}
        return {"config": one(configs), "env_config": one(envs), "seed": one(spec.seeds), "hp": hp}
    domains = {
        "uniform": tune.uniform,
        "loguniform": tune.loguniform,
        "randint": tune.randint,
        "lograndint": tune.lograndint,
    }
    hp = {}
    for key, s in spec.space.items():
        ((kind, args),) = s.items()
        hp[key] = tune.choice(args) if kind == "choice" else domains[kind](*args)
    many = lambda xs: xs[0] if len(xs) == 1 else tune.choice(xs)
    return {"config": many(configs), "env_config": many(envs), "seed": spec.seeds[0], "hp": hp}


def _tuner(spec: SweepSpec, settings: TrialSettings, out: Path, restore: bool) -> Any:
    from ray import tune

    trainable = tune.with_resources(tune.with_parameters(run_trial, settings=settings), {"cpu": spec.cpus_per_trial})
    state = out / "tune"
    if restore and tune.Tuner.can_restore(str(state)):
        print(f"Continuing the sweep in {out} (Ray Tune state {state})", flush=True)
        return tune.Tuner.restore(str(state), trainable, resume_unfinished=True, resume_errored=True)
    search_alg = None
    num_samples = 1
    if spec.search == "optuna":
        import optuna
        from optuna.samplers import TPESampler
        from ray.tune.search.optuna import OptunaSearch

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        search_alg = OptunaSearch(metric=spec.metric, mode="max", sampler=TPESampler(seed=spec.search_seed))
        num_samples = n_trials(spec, settings)
    total = n_trials(spec, settings)
    return tune.Tuner(
        trainable,
        param_space=_param_space(spec, settings),
        tune_config=tune.TuneConfig(
            search_alg=search_alg, num_samples=num_samples, trial_dirname_creator=_trial_dirname
        ),
        run_config=tune.RunConfig(
            name=state.name,
            storage_path=str(out),
            failure_config=tune.FailureConfig(max_failures=spec.max_failures),
            callbacks=[_progress_callback(spec.metric, total)],
            verbose=0,
        ),
    )


def progress_line(trials: list[tuple[str, int, dict]], metric: str, total: int) -> str:
    """Counts of trials by state and the best ``metric`` so far; ``trials``: (Tune status, failures, last result)."""
    status = [t[0] for t in trials]
    counts = {s: status.count(s) for s in ("TERMINATED", "RUNNING", "PENDING", "ERROR")}
    retried = sum(1 for st, failures, _ in trials if failures and st != "ERROR")
    line = (
        f"{counts['TERMINATED']} done, {counts['RUNNING']} running, "
        f"{counts['PENDING'] + max(0, total - len(trials))} pending, {counts['ERROR']} failed"
        + (f" ({retried} retried)" if retried else "")
        + f" of {total}"
    )
    scored = [r for _, _, r in trials if is_num((r or {}).get(metric))]
    if scored:
        r = max(scored, key=lambda r: r[metric])
        line += (
            f"; best {metric} {r[metric]:.4g} ({r.get('trial_key')}: success rate {fmt_number(r.get('success_rate'))} "
            f"at {r.get('timesteps')} steps)"
        )
    return line


def _progress_callback(metric: str, total: int) -> Any:
    """A Ray Tune callback printing :func:`progress_line` when it changes (and once a minute)."""
    from ray import tune

    class Progress(tune.Callback):
        t0: float | None = None
        shown: str | None = None
        shown_at = 0.0

        def on_step_end(self, iteration: int, trials: list, **info: Any) -> None:
            now = time.time()
            self.t0 = self.t0 or now
            line = progress_line([(t.status, t.num_failures, t.last_result) for t in trials], metric, total)
            if line != self.shown or now - self.shown_at > 60:
                print(f"[{PROG} {_dt.timedelta(seconds=int(now - self.t0))}] trials: {line}", flush=True)
                self.shown, self.shown_at = line, now

    return Progress()


def fit(spec: SweepSpec, settings: TrialSettings, out: Path, opts: argparse.Namespace) -> list[tuple[str, str, bool]]:
    """Run (or continue) the sweep on Ray; per Ray Tune trial: its name, the last line of its error (or ""),
    whether it reported results."""
    started = _connect(opts.address, opts.num_cpus)
    try:
        grid = _tuner(spec, settings, out, restore=opts.resume is not None).fit()
    finally:
        if started:
            import ray

            ray.shutdown()
    return [
        (TrialPoint.from_tune(r.config).key, str(r.error).strip().splitlines()[-1] if r.error else "", bool(r.metrics))
        for r in grid
    ]


def trial_counts(tune_trials: list[tuple[str, str, bool]], rows: list[dict[str, Any]], expected: int) -> dict[str, Any]:
    """Trials finished (by the sweep's records: Ray Tune marks a trial it stopped on Ctrl-C TERMINATED too),
    failed after their retries, and whether the sweep stopped before all ran."""
    state = {r["key"]: r["state"] for r in rows}
    finished = sum(1 for key, _, _ in tune_trials if state.get(key) == "done")
    errors = [f"{key}: {err}" for key, err, _ in tune_trials if err and state.get(key) != "done"]
    total = max(len(tune_trials), expected)
    return {
        "trials": total,
        "finished": finished,
        "errors": len(errors),
        "error_messages": errors[:10],
        "interrupted": finished + len(errors) < total,
        "unrecorded": sum(
            1 for k, _, reported in tune_trials if reported and state.get(k, "not started") == "not started"
        ),
    }
