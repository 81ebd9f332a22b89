"""Shipped policy records carry no absolute path of the machine that trained them."""

import re

from dualarm_env.learned import shipped_policies


def test_shipped_run_configs_have_no_absolute_paths():
    for name, folder in shipped_policies().items():
        text = (folder / "config.yaml").read_text()
        assert not re.search(r"(^|[\s:'\"])/(work|root|home|tmp|Users)/", text), f"{name}: absolute path in config.yaml"
