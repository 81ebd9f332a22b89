"""Mutation testing of the env's core modules with mutmut, on a copy of the tree.

Usage (from the repository root; mutmut >= 3.8 installed; results/mutation.md has the numbers)::

    python tools/mutation.py env                  # the step pipeline, reset, reward, termination
    python tools/mutation.py projection metrics benchmark episodes
    python tools/mutation.py env --functions DualArmCarryEnv.step DualArmCarryEnv._get_rew
    python tools/mutation.py env --rerun-survivors    # after adding tests: re-run what survived
    python tools/mutation.py env --rerun-survivors --only '*internal_force*'   # ... or some of it

What it does, per module:

1. Copies the tree at ``--rev`` (default ``HEAD``: ``git archive`` of ``dualarm_env/``, ``tests/``
   and ``pyproject.toml``) into ``--work``/<module> (default: a folder under the system's
   temporary directory), then overlays the working tree's ``tests/test_mutation_*.py`` and the
   module's own overlay files (the benchmark modules and tests). Nothing in the repository is
   ever modified: other people may be editing it, and mutmut writes its mutants into the copy's
   ``mutants/`` folder. ``overlay.json`` records the commit and the overlaid files.
2. Writes a ``setup.cfg`` with a ``[mutmut]`` section: the one file to mutate and the fast,
   relevant test files for it (:data:`MODULES`; files missing at that commit are left out), the
   rendering tests deselected (see :func:`write_config`).
3. Runs ``mutmut run --max-children 1`` on the module's functions (:data:`MODULES` lists them:
   for ``env.py`` the step pipeline, reset, reward and termination, not the rendering or the
   construction helpers; ``--functions`` overrides the list). mutmut applies its standard
   operators one at a time (comparison and arithmetic operator swaps, constant and string
   changes, boolean operators, ``None`` assignments, removed arguments, ...), each in a process
   forked from one that has imported everything, and runs the tests that call the mutated
   function (``pytest -x``, fastest first, under wall-time and CPU-time limits).
4. Prints the share of mutants killed per function and module (a timeout counts as killed; "no
   tests" counts as not killed) and writes every survivor's diff to ``survivors.md`` and the
   numbers (CPU time included) to ``results.json`` in the work folder.

One process, single-threaded BLAS/numba: the machine is shared. Compiled numba kernels
(``dualarm_env/control/kernels.py``) are out of scope: mutmut cannot mutate compiled code, and the
kernels are held to the numpy reference (``projection.py``) by ``tests/test_kernels.py``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field, replace
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEP = "ǁ"  # mutmut's separator in a method's mangled name: x<sep>Class<sep>method


@dataclass(frozen=True)
class Module:
    file: str  # the file to mutate, relative to the root
    tests: tuple[str, ...]  # pytest arguments: test files (or node ids), fastest first is not needed
    functions: tuple[str, ...]  # function names (``Class.method`` for methods); empty = every function
    overlay: tuple[str, ...] = field(default=())  # extra working-tree files copied over the checkout


_ENV_TESTS = (
    "tests/test_episode_meaning.py",
    "tests/test_golden_rollouts.py",
    "tests/test_hostile_inputs.py",
    "tests/test_params.py",
    "tests/test_env.py",
    "tests/test_kernels.py",
    "tests/test_carry_real.py",  # from dad6071 on: arrival at rest, self-collisions, imperfections
)
# The env's step pipeline and reset, by the layer that holds each function (envs/carry/scene.py <
# sensing.py < imperfect.py < pipeline.py < env.py): validate -> command -> project -> simulate ->
# observe -> grip -> reward -> end; reset; the measurements the reward and termination read; the horizon
_ENV_LAYERS = {
    "env": ("env.py", "DualArmCarryEnv", ("step", "reset", "reset_model", "_set_horizon")),
    "env_pipeline": (
        "pipeline.py",
        "ActionPipeline",
        ("_check_action", "joint_rates", "_ref_kinematics", "_command_of", "_drive", "_controller_view"),
    ),
    "env_sensing": (
        "sensing.py",
        "CarrySensing",
        (
            "_observe",
            "_physics_error",
            "_warning_names",
            "_check_grip",
            "_self_collisions",
            "_bar_speeds",
            "_step_state",
            "_get_rew",
            "grasp_wrenches",
            "internal_force",
            "grasp_error",
            "_relative_hand_pose",
        ),
    ),
    "env_imperfect": ("imperfect.py", "ImperfectRobot", ("_noisy_copy", "_sensor_view", "_draw_imperfections")),
    "env_scene": ("scene.py", "CarryScene", ("_set_payload", "_draw_payload", "_start_and_goal")),
}

_BENCHMARK_TESTS = (
    "tests/test_mutation_benchmark.py",
    "tests/test_benchmark.py::test_wilson_interval_known_values",
    "tests/test_benchmark.py::test_counts_tell_successes_from_grasp_breaks_and_time_limits",
)
_BENCHMARK_FILES = (  # not committed yet: the working tree's
    "dualarm_env/evaluation/benchmark.py",
    "dualarm_env/evaluation/bench_output.py",
    "dualarm_env/evaluation/studies.py",
    "dualarm_env/evaluation/episodes.py",
    "dualarm_env/evaluation/report.py",
    "tests/test_benchmark.py",
)

MODULES: dict[str, Module] = {
    **{
        key: Module(
            f"dualarm_env/envs/carry/{file}",
            (*_ENV_TESTS, "tests/test_mutation_env.py"),
            tuple(f"{cls}.{f}" for f in functions) + (("sync_horizon",) if key == "env" else ()),
        )
        for key, (file, cls, functions) in _ENV_LAYERS.items()
    },
    "carry_task": Module(  # the carry task's rules on the task seam (reward, success, start and goal)
        "dualarm_env/envs/carry/task.py",
        (*_ENV_TESTS, "tests/test_mutation_env.py", "tests/test_mutation_success.py"),
        ("CarryTask.sample_poses", "CarryTask.reward", "CarryTask.reset"),
    ),
    "projection": Module(
        "dualarm_env/control/projection.py",
        ("tests/test_projection.py", "tests/test_kernels.py", "tests/test_mutation_projection.py"),
        (),
    ),
    "metrics": Module("dualarm_env/common/metrics.py", ("tests/test_metrics.py", "tests/test_mutation_metrics.py"), ()),
    # the benchmark's counting: an episode -> its record (success, grasp break, ...), records ->
    # the summary row (counts, rate, Wilson interval, means)
    "benchmark": Module(
        "dualarm_env/evaluation/report.py",
        _BENCHMARK_TESTS,
        ("wilson_interval", "mean_std", "summarize"),
        overlay=_BENCHMARK_FILES,
    ),
    "episodes": Module(
        "dualarm_env/evaluation/episodes.py", _BENCHMARK_TESTS, ("run_episode",), overlay=_BENCHMARK_FILES
    ),
    # 2026-12-19: the modules of the ten behaviours results/mutation.md's second section pins
    "residual": Module(
        "dualarm_env/envs/carry/residual.py", ("tests/test_residual.py", "tests/test_mutation_residual.py"), ()
    ),
    "goal_env": Module(
        "dualarm_env/views/goal_env.py",
        ("tests/test_goal_env.py", "tests/test_mutation_success.py"),
        (
            "pose_errors",
            "GoalConditionedCarry.goal_terms",
            "GoalConditionedCarry.compute_reward",
            "_goals",
            "_transition_part",
            "_one_info",
        ),
    ),
    "seed_stats": Module(
        "dualarm_env/evaluation/seed_stats.py",
        ("tests/test_seed_stats.py", "tests/test_mutation_stats.py"),
        ("_config_result", "_improvement", "analyse"),
    ),
    "seed_data": Module(
        "dualarm_env/evaluation/seed_data.py",
        ("tests/test_seed_stats.py", "tests/test_mutation_stats.py"),
        ("score_matrix",),
    ),
    "sweep": Module(
        "dualarm_env/sweep/results.py",
        ("tests/test_sweep.py::test_seed_statistics_per_config_match_numpy", "tests/test_mutation_stats.py"),
        ("summarize_configs", "_pooled"),
    ),
    "learned": Module(
        "dualarm_env/learning/loading.py", ("tests/test_learned.py", "tests/test_mutation_loading.py"), ("load_policy",)
    ),
    "saves": Module("dualarm_env/learning/saves.py", ("tests/test_learned.py", "tests/test_mutation_loading.py"), ()),
    "run_folder": Module(
        "dualarm_env/learning/run_folder.py", ("tests/test_train_resume.py", "tests/test_train_inputs.py"), ()
    ),
    "train_config": Module(
        "dualarm_env/learning/config.py",
        (
            "tests/test_train_inputs.py",
            "tests/test_train.py::test_env_config_preset_and_cli_precedence",
            "tests/test_mutation_loading.py",
        ),
        ("_merge_env_kwargs",),
    ),
}

RENDER_TESTS = (
    "tests/test_env.py::test_rgb_render_shows_arms_and_object",
    "tests/test_hostile_inputs.py::test_camera_by_id_and_numpy_sizes_render",
)
KILLED = {"killed", "timeout", "segfault", "caught by type check"}


def mangled(module: Module, function: str) -> str:
    """mutmut's name pattern of a function's mutants: ``pkg.mod.x_fn__mutmut_*`` / ``pkg.mod.xǁCǁm__mutmut_*``."""
    dotted = module.file.removesuffix(".py").replace("/", ".")
    if "." in function:
        cls, meth = function.split(".")
        return f"{dotted}.x{SEP}{cls}{SEP}{meth}__mutmut_*"
    return f"{dotted}.x_{function}__mutmut_*"


def function_of(name: str) -> str:
    """``Class.method`` or ``function`` of a mutant name."""
    base = re.sub(r"__mutmut_\d+$", "", name.rsplit(".", 1)[-1])
    if base.startswith("x" + SEP):
        _, cls, meth = base.split(SEP)
        return f"{cls}.{meth}"
    return base.removeprefix("x_")


def prepare(name: str, module: Module, work: Path, rev: str) -> None:
    """A fresh checkout of ``rev`` in ``work``, the overlays, and the mutmut configuration.

    ``overlay.json`` records the commit (``rev`` resolved) and the overlaid files."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    resolved = subprocess.run(
        ["git", "rev-parse", "--short", rev], cwd=ROOT, check=True, capture_output=True, text=True
    )
    rev = resolved.stdout.strip()
    archive = subprocess.run(
        ["git", "archive", "--format=tar", rev, "dualarm_env", "tests", "pyproject.toml"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(work, filter="data")
    overlay = [p.relative_to(ROOT) for p in sorted((ROOT / "tests").glob("test_mutation_*.py"))]
    overlay += [Path(p) for p in module.overlay]
    for rel in overlay:
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, work / rel)
    (work / "overlay.json").write_text(json.dumps({"rev": rev, "overlay": [str(p) for p in overlay]}))
    write_config(module, work)


def write_config(module: Module, work: Path) -> None:
    """``setup.cfg``'s ``[mutmut]`` section: the file to mutate and the module's test files that exist."""
    tests = [t for t in module.tests if (work / t.split("::")[0]).exists()]
    cfg = [
        "[mutmut]",
        "source_paths=dualarm_env",
        f"only_mutate={module.file}",
        "pytest_add_cli_args_test_selection=",
        *(f"    {t}" for t in tests),
        "use_git_change_detection=false",
        # Rendering is out of scope, and unsafe here: the children are forked from the process
        # that ran the tests once, and a fork of a process holding Mesa's render threads
        # deadlocks when it renders again.
        "pytest_add_cli_args=",
        *(f"    --deselect={t}" for t in RENDER_TESTS),
        # mutmut's limits per mutant: wall 15 x (its tests' clean duration + 1 s), CPU twice that
        # (its default; the machine is shared, so wall time runs slower than in the clean run)
        "timeout_multiplier=15.0",
        "",
    ]
    (work / "setup.cfg").write_text("\n".join(cfg))


def run_mutmut(work: Path, patterns: list[str]) -> tuple[int, float, float]:
    """``mutmut run`` in ``work``; returns (exit code, wall [s], CPU of mutmut and its children [s])."""
    env = dict(
        os.environ,
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        NUMBA_NUM_THREADS="1",
        MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
    )
    env.pop("PYTHONPATH", None)  # the copy's package is imported from mutants/ (mutmut puts it first)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.time()
    with open(work / "mutmut.log", "ab") as log:
        rc = subprocess.call(
            ["mutmut", "run", "--max-children", "1", *patterns], cwd=work, env=env, stdout=log, stderr=log
        )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return rc, time.time() - t0, cpu


def load_results(module: Module, work: Path) -> dict[str, str]:
    """{mutant name: status} of the module's selected functions, from mutmut's meta file."""
    sys.path.insert(0, str(work))
    from mutmut.stats import status_by_exit_code  # noqa: PLC0415 (mutmut is a tool, not a dependency)

    meta = json.loads((work / "mutants" / (module.file + ".meta")).read_text())
    wanted = set(module.functions)
    return {
        k: status_by_exit_code[v] for k, v in meta["exit_code_by_key"].items() if not wanted or function_of(k) in wanted
    }


def report(name: str, module: Module, work: Path, statuses: dict[str, str], cpu: float, wall: float) -> dict:
    commit = json.loads((work / "overlay.json").read_text())["rev"]
    per_fn: dict[str, dict[str, int]] = {}
    for k, s in statuses.items():
        c = per_fn.setdefault(function_of(k), {})
        c[s] = c.get(s, 0) + 1
    total = len(statuses)
    killed = sum(s in KILLED for s in statuses.values())
    survivors = sorted(k for k, s in statuses.items() if s not in KILLED)
    print(f"\n{name}: {module.file} at {commit}: {killed}/{total} killed ({100 * killed / max(total, 1):.1f}%), "
          f"CPU {cpu:.0f} s, wall {wall:.0f} s")  # fmt: skip
    for fn, c in sorted(per_fn.items()):
        n = sum(c.values())
        n_killed = sum(v for s, v in c.items() if s in KILLED)
        other = ", ".join(f"{s} {v}" for s, v in sorted(c.items()) if s not in KILLED)
        print(f"  {fn:32s} {n_killed:4d}/{n:<4d} {other}")
    diffs = []
    for mutant in survivors:
        show = subprocess.run(["mutmut", "show", mutant], cwd=work, capture_output=True, text=True)
        diffs.append(show.stdout.strip())
    (work / "survivors.md").write_text("\n\n".join(diffs) + "\n")
    res = {
        "module": module.file,
        "commit": commit,
        "functions": list(module.functions),
        "total": total,
        "killed": killed,
        "by_status": {s: sum(v == s for v in statuses.values()) for s in sorted(set(statuses.values()))},
        "by_function": per_fn,
        "survivors": survivors,
        "cpu_s": cpu,
        "wall_s": wall,
    }
    (work / "results.json").write_text(json.dumps(res, indent=1, ensure_ascii=False))
    print(f"  survivors ({len(survivors)}): {work / 'survivors.md'}")
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("modules", nargs="+", choices=tuple(MODULES))
    ap.add_argument("--rev", default="HEAD", help="git revision whose files are mutated (default: HEAD)")
    ap.add_argument(
        "--functions",
        nargs="+",
        default=None,
        metavar="NAME",
        help="mutate these functions (``Class.method`` or ``function``) instead of the module's list",
    )
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "dualarm-mutation")
    ap.add_argument(
        "--rerun-survivors",
        action="store_true",
        help="keep the work folder, refresh the overlaid tests, and re-run only the mutants that survived",
    )
    ap.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="PATTERN",
        help="with --rerun-survivors: only the survivors matching these fnmatch patterns (the ones new tests target)",
    )
    args = ap.parse_args(argv)
    if shutil.which("mutmut") is None:
        print("error: mutmut is not installed (pip install mutmut)", file=sys.stderr)
        return 1
    for name in args.modules:
        module, work = MODULES[name], args.work / name
        if args.functions:
            module = replace(module, functions=tuple(args.functions))
        spent = (0.0, 0.0)  # CPU and wall time of earlier runs in this work folder [s]
        if args.rerun_survivors:
            old = json.loads((work / "results.json").read_text())
            spent = (old["cpu_s"], old["wall_s"])
            patterns = [m for m in old["survivors"] if not args.only or any(fnmatch(m, p) for p in args.only)]
            for rel in json.loads((work / "overlay.json").read_text())["overlay"]:
                shutil.copy2(ROOT / rel, work / rel)
            for p in sorted((ROOT / "tests").glob("test_mutation_*.py")):
                shutil.copy2(p, work / "tests" / p.name)
            write_config(module, work)
            stats = work / "mutants" / "mutmut-stats.json"
            stats.unlink(missing_ok=True)  # new tests: collect which tests call which function again
            if not patterns:
                print(f"{name}: no survivor to re-run")
                continue
        else:
            prepare(name, module, work, args.rev)
            patterns = [mangled(module, f) for f in module.functions] or [
                module.file.removesuffix(".py").replace("/", ".") + ".*"
            ]
        rc, wall, cpu = run_mutmut(work, patterns)
        if rc not in (0, 1):
            print(f"error: mutmut exited with {rc}; see {work / 'mutmut.log'}", file=sys.stderr)
            return rc
        statuses = load_results(module, work)
        report(name, module, work, statuses, spent[0] + cpu, spent[1] + wall)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
