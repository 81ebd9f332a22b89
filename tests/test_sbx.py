"""dualarm_env.sbx_backend (``dualarm-train --algo sbx_sac``): SBX's SAC (JAX) as an optional trainer backend.

The cases that import JAX (XLA threads, flax activations, what is refused, a real run through
the trainer, resume and the policy loader) are tests/sbx_cases.py, run here in a child pytest so
this process never starts JAX's threads; here: that SB3 users never import JAX, and the error
without the extra. Seeded.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from dualarm_env.train_schema import ALGOS, OFF_POLICY, SAC_FAMILY  # noqa: E402

from dualarm_env import learned as L  # noqa: E402
from dualarm_env import sbx_backend as B  # noqa: E402
from dualarm_env.exceptions import ConfigError  # noqa: E402


def test_the_trainer_lists_sbx_without_importing_jax():
    code = (
        "import sys; from dualarm_env import train_schema as S, learned as L; "
        "assert 'sbx_sac' in S.ALGOS and 'sbx_sac' in list(S.ALGOS) and 'sbx_sac' in L.ALGO_NAMES; "
        "S.load_config('sac_lowpass', 'sac'); "
        "assert 'jax' not in sys.modules and 'sbx' not in sys.modules, 'imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert "sbx_sac" in OFF_POLICY and "sbx_sac" in SAC_FAMILY and len(ALGOS) == len(list(ALGOS))


def test_a_missing_sbx_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "sbx", None)  # import sbx raises ImportError
    with pytest.raises(ConfigError, match=r"--algo sbx_sac needs the optional sbx-rl package.*dualarm-env\[sbx\]"):
        B.sbx_sac()
    with pytest.raises(ConfigError, match="sbx-rl"):
        L.algo_class("sbx_sac")


def test_the_jax_cases_pass_in_a_child_process():
    """tests/sbx_cases.py: XLA threads, flax activations, what is refused, a real run with resume and loading."""
    if importlib.util.find_spec("sbx") is None:  # not importorskip: that would start JAX here
        pytest.skip("sbx-rl is not installed (extra [sbx])")
    cases = Path(__file__).with_name("sbx_cases.py")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(cases)],
        capture_output=True, text=True, cwd=cases.parent.parent,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout and "skipped" not in proc.stdout and "failed" not in proc.stdout
    assert "jax" not in sys.modules  # nor here, after the SB3 tests above
