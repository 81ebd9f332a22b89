"""The optional SBX backend: ``dualarm-train --algo sbx_sac`` is SBX's SAC (``sbx-rl``, JAX, by the SB3 authors).

SBX re-implements SB3's algorithms in JAX behind SB3's API, so the trainer, its saves, resume,
evaluation and the benchmark use it as they use SB3's SAC; a config for ``sac`` (e.g.
``--config sac_lowpass``) is a config for ``sbx_sac``. What differs: ``policy_kwargs``'
``activation_fn`` is the flax function that computes the same; ``optimizer_class`` (torch optimizers)
and ``noise_type: pink`` (it patches SB3's torch actor) are refused; XLA runs on one thread,
as the trainer runs torch (``XLA_FLAGS`` set before JAX is imported; a value you set yourself
is kept). SB3 stays the default and the dependency; this one is ``pip install 'dualarm-env[sbx]'``.
"""

from __future__ import annotations

import functools
import os
from typing import Any

from dualarm_env.exceptions import ConfigError

__all__ = ["XLA_ONE_THREAD", "flax_activation", "sbx_sac"]

XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def sbx_sac() -> Any:
    """SBX's SAC class; ConfigError naming the extra if sbx-rl is not installed."""
    os.environ.setdefault("XLA_FLAGS", XLA_ONE_THREAD)
    try:
        from sbx import SAC
    except ImportError as exc:
        raise ConfigError(
            f"--algo sbx_sac needs the optional sbx-rl package (JAX): pip install 'dualarm-env[sbx]' ({exc})"
        ) from exc
    return SAC


def flax_activation(name: str) -> Any:
    """The flax.linen function computing what torch's activation of that name (train_schema.ACTIVATIONS) computes:
    the same function, not only the same name (flax's ``gelu`` defaults to the tanh approximation; torch's is exact)."""
    import flax.linen as nn

    fn = getattr(nn, name, None)
    if fn is None:
        raise ConfigError(f"activation_fn={name!r} has no flax.linen function")
    return functools.partial(nn.gelu, approximate=False) if name == "gelu" else fn
