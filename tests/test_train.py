"""dualarm_env.train (dualarm-train): smoke runs of SAC/TD3/PPO, resume, config validation, bad model files.

Signals (Ctrl-C, SIGTERM, kill -9): test_train_signals.py; damaged saves, what a resume continues
and bad run folders: test_train_resume.py; where config errors point: test_train_inputs.py; how long a
run trains, runs refused for learning nothing, the run folder's size, --help: test_train_plan.py.

CI-sized: episodes are cut to 50 steps (reserved config key ``max_episode_steps``), networks to
64x64, runs to a few hundred steps. Subprocesses run in a temporary folder outside the clone,
with shipped configs named, not pathed: what an installed package sees.
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
pytest.importorskip("tensorboard")

from dualarm_env.config import CONFIG_DIR, available, parse_yaml  # noqa: E402
from dualarm_env.layout import OBS  # noqa: E402

from dualarm_env import exceptions  # noqa: E402
from dualarm_env import learned as L  # noqa: E402
from dualarm_env import train as T  # noqa: E402
from dualarm_env.learning import models as M  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

SMALL = [
    "--hyperparams",
    "max_episode_steps=50",
    "--hyperparams",
    "policy_kwargs.net_arch=[64, 64]",
    "--no-progress",
]
ALGO_SMALL = {
    "sac": ["--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=64"],
    "td3": ["--hyperparams", "learning_starts=100", "--hyperparams", "batch_size=64"],
    # two subprocess envs (the shipped config) with short rollouts: 3 updates in 300 steps
    "ppo": [
        "--hyperparams",
        "n_steps=64",
        "--hyperparams",
        "batch_size=64",
        "--hyperparams",
        "policy_kwargs.net_arch={pi: [64, 64], vf: [64, 64]}",
    ],
}


def run_cli(args, cwd, timeout=150, launcher=False):
    """``python -m dualarm_env.train`` (or the clone's thin launcher train/train.py) in ``cwd``."""
    head = [str(ROOT / "train" / "train.py")] if launcher else ["-m", "dualarm_env.train"]
    return subprocess.run([sys.executable, *head, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def strings(x):
    """Every string in a YAML document."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield str(k)
            yield from strings(v)
    elif isinstance(x, list):
        for v in x:
            yield from strings(v)
    elif isinstance(x, str):
        yield x


def only_run(parent: Path) -> Path:
    runs = [p for p in parent.iterdir() if p.is_dir()]
    assert len(runs) == 1, runs
    return runs[0]


# ------------------------------------------------------------------------------ smoke runs
@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_smoke_run_writes_a_complete_run_folder(algo, tmp_path):
    # the shipped config by name, a relative run folder, from a folder outside the clone; sac
    # goes through the clone's launcher, td3 and ppo through `python -m dualarm_env.train`
    args = [
        "--algo",
        algo,
        "--config",
        algo,
        "--seed",
        "3",
        "--total-timesteps",
        "300",
        "--eval-freq",
        "150",
        "--eval-episodes",
        "1",
        "--checkpoint-freq",
        "150",
        "--run-dir",
        "runs",
        *SMALL,
        *ALGO_SMALL[algo],
    ]
    proc = run_cli(args, cwd=tmp_path, launcher=algo == "sac")
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = only_run(tmp_path / "runs")
    assert run.name.startswith(f"DualArmCarry-v0__{algo}__3__")

    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith(f"Run saved to {run.relative_to(tmp_path)}: model.zip, config.yaml")
    for item in ("checkpoints/", "eval/", "monitor/", "tb/"):
        assert item in last

    text = (run / "config.yaml").read_text()
    cfg = yaml.safe_load(text)
    rel = run.relative_to(tmp_path)
    assert text.startswith(f"# Resolved by dualarm-train; resume with: dualarm-train --resume {rel}")
    # no path of this machine: the shipped config by its name, the run folder as given
    assert cfg["config_file"] == algo and cfg["run_dir"] == str(run.relative_to(tmp_path))
    for s in strings(cfg):
        assert not os.path.isabs(s) and str(tmp_path) not in s and str(ROOT) not in s, s
    assert cfg["algo"] == algo and cfg["seed"] == 3 and cfg["n_timesteps"] == 300
    # the horizon is gym.make's max_episode_steps only, never an env argument
    assert cfg["max_episode_steps"] == 50 and "max_episode_steps" not in cfg["env_kwargs"]
    assert cfg["env_kwargs_effective"]["max_episode_steps"] == 50
    assert cfg["hyperparams"]["policy_kwargs"]["net_arch"] in ([64, 64], {"pi": [64, 64], "vf": [64, 64]})
    assert cfg["eval"] == {"freq": 150, "episodes": 1, "seed": 10003, "deterministic": True}
    assert set(cfg["versions"]) >= {"stable_baselines3", "torch", "gymnasium", "mujoco"}
    assert cfg["command"].startswith(f"dualarm-train --algo {algo} --config {algo}")
    assert "--total-timesteps 300" in cfg["command"]
    assert cfg["env_kwargs_effective"]["action_mode"] == "master"

    model = T.load_model(algo, run / "model.zip")
    # whole rollouts: sac/td3 train_freq 8 x 1 env, ppo n_steps 64 x 2 envs; said at the end
    assert model.num_timesteps == {"sac": 304, "td3": 304, "ppo": 384}[algo]
    assert f"; total {model.num_timesteps}, not the 300 asked: SB3 trains in whole rollouts" in proc.stdout
    n_envs = cfg["n_envs"]
    monitors = sorted((run / "monitor").glob("*.monitor.csv"))
    assert len(monitors) == n_envs
    assert "is_success" in monitors[0].read_text().splitlines()[1]
    assert any((run / "tb").rglob("events.out.tfevents.*"))

    ev = np.load(run / "eval" / "evaluations.npz")
    assert list(ev["timesteps"])[:1] == [150] and "successes" in ev
    log = (run / "eval" / "log.csv").read_text().splitlines()
    assert log[0].startswith("timesteps,mean_reward,std_reward,success_rate")
    assert len(log) == 1 + len(ev["timesteps"])
    assert list((run / "checkpoints").glob("model_*_steps.zip"))

    if algo in ("sac", "td3"):
        assert (run / "replay_buffer.pkl").is_file()
        assert not list((run / "checkpoints").glob("*replay_buffer*"))  # one buffer, in the run folder
    else:
        assert cfg["normalize"] and n_envs == 2 and cfg["vec_env"] == "subproc"
        assert not (run / "replay_buffer.pkl").exists()
    # the shipped configs decide whether observations are normalized; the files must match
    assert (run / "vecnormalize.pkl").is_file() == bool(cfg["normalize"])
    assert bool(list((run / "checkpoints").glob("model_vecnormalize_*_steps.pkl"))) == bool(cfg["normalize"])

    # load_policy: raw observations in, actions out (normalized with the run's statistics)
    import gymnasium as gym

    pol = L.load_policy(run, env=gym.make("DualArmCarry-v0"))
    assert (pol.obs_rms is not None) == bool(cfg["normalize"])
    obs, _ = gym.make("DualArmCarry-v0").reset(seed=0)
    action, _ = pol.predict(obs)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1)
    assert pol.env is not None and pol.config["algo"] == algo
    assert T.load_policy is L.load_policy  # the old import path still works


# ------------------------------------------------------------------------------ resume
@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """A 200-step SAC run (in-process), copied by the tests that change it."""
    parent = tmp_path_factory.mktemp("base")
    run = T.main(
        [
            "--algo",
            "sac",
            "--total-timesteps",
            "200",
            "--run-dir",
            str(parent),
            "--run-name",
            "base",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "1",
            "--checkpoint-freq",
            "100",
            "--hyperparams",
            "learning_starts=50",
            "--hyperparams",
            "batch_size=64",
            *SMALL,
        ]
    )
    return run


def copy_run(base: Path, tmp_path: Path) -> Path:
    dst = tmp_path / base.name
    shutil.copytree(base, dst)
    return dst


def monitor_rows(run: Path) -> list[str]:
    return (run / "monitor" / "0.monitor.csv").read_text().splitlines()


def test_resume_continues_timesteps_buffer_and_logs(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    first = T.load_model("sac", run / "model.zip")
    assert 200 <= first.num_timesteps < 400
    rows_before = len(monitor_rows(run))

    out = T.main(
        [
            "--resume",
            str(run),
            "--total-timesteps",
            "400",
            "--eval-freq",
            "100",
            "--eval-episodes",
            "1",
            "--checkpoint-freq",
            "100",
            "--no-progress",
        ]
    )
    assert out == run
    model = T.load_model("sac", run / "model.zip")
    assert model.num_timesteps >= 400
    model.load_replay_buffer(run / "replay_buffer.pkl")
    assert model.replay_buffer.size() == model.num_timesteps  # 200 old + 200 new transitions

    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["n_timesteps"] == 400 and len(cfg["resumes"]) == 1
    assert cfg["resumes"][0]["timesteps"] == first.num_timesteps
    rows = monitor_rows(run)
    assert len(rows) > rows_before and sum(r.startswith("#") for r in rows) == 1  # appended, one header
    ev = np.load(run / "eval" / "evaluations.npz")
    assert list(ev["timesteps"]) == [100, 200, 300, 400]  # earlier evaluations kept
    assert len((run / "eval" / "log.csv").read_text().splitlines()) == 5
    assert [p.name for p in (run / "tb").iterdir()] == ["run_1"]  # same TensorBoard run continued


def test_resume_picks_the_newest_checkpoint_when_it_is_newer(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    (run / "model.zip").unlink()
    (run / "model.json").unlink()  # replay_buffer.pkl stays: the newest checkpoint's buffer too
    ckpt = T.latest_model(run)
    assert ckpt.name == "model_200_steps.zip"
    T.main(
        [
            "--resume",
            str(run),
            "--total-timesteps",
            "264",
            "--eval-freq",
            "0",
            "--checkpoint-freq",
            "0",
            "--no-progress",
        ]
    )
    model = T.load_model("sac", run / "model.zip")
    assert model.num_timesteps >= 264
    model.load_replay_buffer(run / "replay_buffer.pkl")
    # the checkpoint's buffer was loaded (an empty one would hold 64), and it is not one short:
    # checkpoints are saved where SB3 has stored every counted step (a rollout boundary)
    assert model.replay_buffer.size() == model.num_timesteps


def test_resume_with_no_model_names_the_expected_path(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    (run / "model.zip").unlink()
    shutil.rmtree(run / "checkpoints")
    with pytest.raises(T.ModelLoadError, match=r"no model to resume.*model\.zip"):
        T.main(["--resume", str(run), "--no-progress"])
    with pytest.raises(T.ConfigError, match="config.yaml.*does not exist"):
        T.main(["--resume", str(tmp_path / "nowhere"), "--no-progress"])


def test_algo_load_errors_are_reraised_with_the_path(base_run, tmp_path):
    # a zip that looks like a model (readable "data") but has no weights: ALGO.load itself fails
    bad = tmp_path / "model.zip"
    with zipfile.ZipFile(base_run / "model.zip") as src, zipfile.ZipFile(bad, "w") as dst:
        dst.writestr("data", src.read("data"))
    assert L.zip_timesteps(bad) >= 200
    with pytest.raises(T.ModelLoadError, match=f"cannot load sac model '{bad}'"):
        T.load_model("sac", bad)
    with pytest.raises(T.ModelLoadError, match="does not exist"):
        T.load_model("sac", tmp_path / "missing.zip")
    with pytest.raises(T.ModelLoadError, match="does not exist"):
        T.load_policy(tmp_path / "missing.zip", algo="sac")


def test_load_policy_reads_the_algo_from_the_zip(base_run, tmp_path):
    z = tmp_path / "m.zip"
    shutil.copy(base_run / "model.zip", z)  # no config.yaml, no statistics next to it
    with pytest.warns(UserWarning, match="RAW observations"):
        pol = L.load_policy(z)
    assert type(pol.model).__name__ == "SAC" and pol.obs_rms is None and pol.env is None


def test_load_policy_refuses_a_normalised_run_without_its_statistics(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["normalize"]["norm_obs"]  # the shipped sac config normalises observations
    assert L.load_policy(run).stats_path == run / "vecnormalize.pkl"
    (run / "vecnormalize.pkl").unlink()
    with pytest.raises(T.ModelLoadError, match="no VecNormalize statistics were found; looked at: .*vecnormalize.pkl"):
        L.load_policy(run)


# ------------------------------------------------------------------------------ config validation
def write_cfg(tmp_path, entry, env_id="DualArmCarry-v0"):
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump({env_id: entry}))
    return p


@pytest.mark.parametrize("name", available("train"))
def test_shipped_configs_validate(name):
    algo = name.split("_")[0]
    ids = [k for k in yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text()) if not k.startswith("_")]
    assert ids, f"{name} has no env id"
    for env_id in ids:  # every entry: DualArmCarry-v0, the suite's tasks, DualArmCarryPrimitive-v0
        cfg = T.load_config(name, algo, env_id=env_id)
        assert cfg == T.load_config(CONFIG_DIR / f"{name}.yaml", algo, env_id=env_id)  # by name or by path
        kw = T.build_hyperparams(algo, cfg["hyperparams"])
        assert kw["policy_kwargs"]["activation_fn"].__module__.startswith("torch.nn")
        assert cfg["n_timesteps"] > 0


def test_nosmooth_config_is_sac_without_the_smoothness_terms():
    base = T.load_config("sac", "sac")
    abl = T.load_config("sac_nosmooth", "sac")
    assert abl["env_kwargs"] == {"action_rate_weight": 0.0, "joint_jerk_weight": 0.0}
    assert base["env_kwargs"] == {}  # the env's own smoothness defaults
    assert {k: v for k, v in abl.items() if k != "env_kwargs"} == {k: v for k, v in base.items() if k != "env_kwargs"}


def test_yaml_exponent_floats_and_lin_schedules(tmp_path):
    cfg = T.load_config(write_cfg(tmp_path, {}), "sac", overrides={"learning_rate": parse_yaml("lin_1e-3", "x")})
    kw = T.build_hyperparams("sac", cfg["hyperparams"])
    assert kw["learning_rate"](1.0) == pytest.approx(1e-3) and kw["learning_rate"](0.5) == pytest.approx(5e-4)
    p = tmp_path / "exp.yaml"
    p.write_text("DualArmCarry-v0:\n  learning_rate: 3e-4\n  buffer_size: 1e5\n  train_freq: [1, episode]\n")
    cfg = T.load_config(p, "sac")
    assert cfg["hyperparams"]["learning_rate"] == 3e-4 and cfg["hyperparams"]["buffer_size"] == 100000
    assert T.build_hyperparams("sac", cfg["hyperparams"])["train_freq"] == (1, "episode")


@pytest.mark.parametrize(
    "algo, entry, pattern",
    [
        ("sac", {"learning_rat": 1e-3}, r"unknown key\(s\) \['learning_rat'\].*allowed keys.*learning_rate"),
        ("ppo", {"buffer_size": 10}, r"unknown key\(s\) \['buffer_size'\] for ppo"),
        ("sac", {"learning_rate": -1e-3}, r"learning_rate=-0\.001 is invalid: expected a finite number > 0"),
        ("sac", {"gamma": 1.5}, r"gamma=1\.5 is invalid"),
        ("sac", {"batch_size": "big"}, r"batch_size='big' is invalid: expected an int >= 1"),
        ("sac", {"n_envs": 0}, r"n_envs=0 is invalid: expected an int >= 1"),
        ("sac", {"train_freq": [4, "minute"]}, r"train_freq\[1\]='minute'"),
        ("sac", {"ent_coef": "sometimes"}, r"ent_coef='sometimes' is invalid"),
        (
            "sac",
            {"policy_kwargs": {"activation_fn": "swish"}},
            r"activation_fn='swish' is unknown: expected one of \[.*'relu'",
        ),
        ("sac", {"policy_kwargs": {"net_arch": [256, -1]}}, r"net_arch=\[256, -1\] is invalid"),
        ("sac", {"policy_kwargs": "big"}, r"policy_kwargs='big' is invalid: expected a mapping"),
        ("ppo", {"normalize": {"norm_everything": True}}, r"normalize has unknown key\(s\) \['norm_everything'\]"),
        ("ppo", {"policy": "TransformerPolicy"}, r"policy='TransformerPolicy' is invalid: expected one of"),
        ("ppo", {"noise_type": "normal"}, r"noise_type is for SAC/TD3 only"),
        ("td3", {"noise_type": "brown"}, r"noise_type='brown' is invalid"),
        ("sac", {"noise_type": "pink", "use_sde": True}, r"noise_type: pink and use_sde: true .* choose one"),
        ("sac", {"seed": 3}, r"\['seed'\] cannot be set in a config.*--seed"),
        ("sac", {"vec_env": "ray"}, r"vec_env='ray' is invalid"),
        ("sac", {"optimize_memory_usage": "yes"}, r"optimize_memory_usage='yes' is invalid: expected true or false"),
        ("dqn", {}, r"unknown algo 'dqn': expected one of \['caps', 'ppo', 'sac', 'sbx_sac', 'td3'\]"),
    ],
)
def test_config_errors_name_the_problem(tmp_path, algo, entry, pattern):
    with pytest.raises(T.ConfigError, match=pattern):
        T.load_config(write_cfg(tmp_path, entry), algo)


def test_unknown_env_id_lists_the_ids_present(tmp_path):
    with pytest.raises(
        T.ConfigError, match=r"env id 'Other-v1' is not in config file .*env ids present: \['DualArmCarry-v0'\]"
    ):
        T.load_config("sac", "sac", env_id="Other-v1")
    with pytest.raises(T.ConfigError, match="neither an existing file nor a shipped name"):
        T.load_config(tmp_path / "none.yaml", "sac")


def test_bad_input_fails_before_any_env_is_built(tmp_path, monkeypatch):
    def no_envs(*a, **k):
        raise AssertionError("an env was built")

    monkeypatch.setattr(M, "build_envs", no_envs)
    base = ["--run-dir", str(tmp_path), "--no-progress", "--total-timesteps", "10"]
    cases = [
        (["--algo", "sac", "--hyperparams", "learning_rate=-1"], "learning_rate=-1"),
        (["--algo", "sac", "--hyperparams", "policy_kwargs.activation_fn=swish"], "activation_fn='swish'"),
        (["--algo", "sac", "--env-arg", "bogus=1"], r"unknown env argument\(s\) \['bogus'\]"),
        (["--algo", "sac", "--env-arg", "novalue"], "expected KEY=VALUE"),
        (["--algo", "sac", "--env-kwargs", "[1, 2]"], "expected a mapping"),
        (["--algo", "sac", "--env-config", str(tmp_path / "x.yaml")], "--env-config: .* neither an existing file"),
        (["--algo", "sac", "--env-config", "harder"], r"--env-config: .*shipped env configs: \[.*'hard'"),
        (["--algo", "sac", "--config", "nope"], r"--config: .*shipped train configs: \[.*'sac', 'sac_lowpass'"),
        (["--algo", "td3", "--config", "sac"], r"unknown key\(s\) \[.*'ent_coef'.*\] for td3"),
        (
            ["--algo", "sac", "--env-arg", "max_episode_steps=80", "--hyperparams", "max_episode_steps=50"],
            "env argument max_episode_steps=80 contradicts max_episode_steps=50",
        ),
    ]
    for argv, pattern in cases:
        with pytest.raises(T.ConfigError, match=pattern):
            T.main(base + argv)
    assert list(tmp_path.iterdir()) == []  # no run folder left behind


def test_bad_env_value_is_reported_and_leaves_no_run_folder(tmp_path):
    with pytest.raises(T.ConfigError, match="action_mode='sideways' is invalid"):
        T.main(["--algo", "sac", "--run-dir", str(tmp_path), "--env-arg", "action_mode=sideways", "--no-progress"])
    assert list(tmp_path.iterdir()) == []


def test_cli_usage_errors_exit_2():
    with pytest.raises(SystemExit) as e:
        T.parse_args(["--config", "x.yaml"])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        T.parse_args(["--algo", "sac", "--n-envs", "0"])


def test_env_config_preset_and_cli_precedence(tmp_path):
    # later wins: config file env_kwargs < --env-config < --env-kwargs < --env-arg
    preset = tmp_path / "preset.yaml"
    preset.write_text("task: hard\naction_mode: object\n")
    args = T.parse_args(
        [
            "--algo",
            "sac",
            "--env-config",
            str(preset),
            "--env-kwargs",
            '{"action_mode": "projected"}',
            "--env-arg",
            "pos_weight=2",
            "--total-timesteps",
            "77",
        ]
    )
    cfg = T.resolve_config(args, "cmd")
    from_file = T.load_config("sac", "sac")["env_kwargs"]  # lowest precedence
    assert cfg["env_kwargs"] == {**from_file, "task": "hard", "action_mode": "projected", "pos_weight": 2}
    assert cfg["n_timesteps"] == 77 and cfg["env_config"] == str(preset)
    assert cfg["env_kwargs_effective"]["task"] == "hard" and "rot_weight" in cfg["env_kwargs_effective"]


def test_resume_keeps_stored_settings_and_rejects_fixed_flags(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    with pytest.raises(SystemExit) as e:
        T.main(["--resume", str(run), "--seed", "5", "--hyperparams", "gamma=0.9"])
    assert e.value.code == 2
    # already at the total: nothing to train, the stored eval/checkpoint settings stay
    T.main(["--resume", str(run), "--no-progress"])
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["eval"]["freq"] == 100 and cfg["checkpoint_freq"] == 100 and len(cfg["resumes"]) == 1


def test_resume_reads_an_old_style_run_record(base_run, tmp_path, recwarn):
    # the trainer before the packaging refactor also stored the horizon as an env argument, and
    # the rendering arguments among the effective ones
    run = copy_run(base_run, tmp_path)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["env_kwargs"]["max_episode_steps"] = cfg["max_episode_steps"]
    cfg["env_kwargs_effective"].update(config=None, render_mode=None, width=480, height=480, camera_name="front")
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert T.main(["--resume", str(run), "--no-progress"]) == run  # at its total already: loads, saves
    assert not [w for w in recwarn if "env defaults changed" in str(w.message)]


# ------------------------------------------------------------------------------ the packaged layout
def test_errors_are_the_packages():
    assert T.ConfigError is exceptions.ConfigError and T.ModelLoadError is exceptions.ModelLoadError
    assert issubclass(T.ConfigError, ValueError) and issubclass(T.ModelLoadError, ValueError)
    assert issubclass(T.ConfigError, T.TrainError) and issubclass(T.ModelLoadError, T.TrainError)


def test_configs_by_name_and_user_files_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative paths are read against the working directory
    shutil.copy(CONFIG_DIR / "sac.yaml", "my_sac.yaml")
    cfg = T.resolve_config(T.parse_args(["--algo", "sac", "--config", "my_sac.yaml", "--env-config", "hard"]), "cmd")
    assert cfg["config_file"] == "my_sac.yaml" and cfg["env_config"] == "hard"
    hard = yaml.safe_load((CONFIG_DIR / "env" / "hard.yaml").read_text())
    assert cfg["env_kwargs"] == hard and cfg["env_kwargs_effective"]["object_mass_range"] == hard["object_mass_range"]
    lowpass = T.resolve_config(T.parse_args(["--algo", "sac", "--config", "sac_lowpass"]), "cmd")
    assert lowpass["config_file"] == "sac_lowpass" and lowpass["env_kwargs"] == {"action_smoothing": 0.8}
    assert T.resolve_config(T.parse_args(["--algo", "ppo"]), "cmd")["config_file"] == "ppo"  # default: --algo's


def test_the_horizon_is_only_gym_makes_max_episode_steps():
    def elapsed_after_one_step(env):
        env.reset(seed=0)
        obs = env.step(np.zeros(env.action_space.shape, dtype=np.float32))[0]
        env.close()
        return float(obs[OBS["elapsed"]][0])

    assert elapsed_after_one_step(T.make_env("DualArmCarry-v0", {}, 50)()) == pytest.approx(1 / 50)
    # an old run's record kept it among the env arguments: read as the horizon
    assert elapsed_after_one_step(T.make_env("DualArmCarry-v0", {"max_episode_steps": 40})()) == pytest.approx(1 / 40)
    with pytest.raises(T.ConfigError, match="contradicts"):
        T.make_env("DualArmCarry-v0", {"max_episode_steps": 40}, 50)


def test_cli_returns_exit_codes(tmp_path, capsys):
    assert T.cli(["--help"]) == 0
    assert "usage: dualarm-train" in capsys.readouterr().out
    assert T.cli(["--algo", "sac", "--config", "nope", "--run-dir", str(tmp_path)]) == 1
    assert "error: --config: " in capsys.readouterr().err
    assert T.cli(["--config", "sac"]) == 2  # --algo missing
    assert list(tmp_path.iterdir()) == []


def test_launcher_is_thin_and_runs_from_anywhere(tmp_path):
    text = (ROOT / "train" / "train.py").read_text()
    assert "sys.path" not in text and len([ln for ln in text.splitlines() if ln.strip()]) <= 4
    for head in ([str(ROOT / "train" / "train.py")], ["-m", "dualarm_env.train"]):
        r = subprocess.run([sys.executable, *head, "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "usage: dualarm-train" in r.stdout, r.stderr
