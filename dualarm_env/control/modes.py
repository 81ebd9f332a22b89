"""The action parametrisations of ``DualArmCarry-v0``, in one registry: :data:`ACTION_MODES`.

Each :class:`ActionMode` says how big the action is, which branch of the compiled projection
(:func:`dualarm_env.control.kernels.joint_rates`) turns it into joint rates, which numpy function
of :mod:`dualarm_env.control.projection` is that branch's reference, whether the step needs the
left chain's Jacobian at the right tool point, and what the action means. The env, its parameter
check, the scripted policies and the benchmark read the mode from here, so nothing else spells
out the list of modes or their sizes.

How to add a mode ``"name"``:

1. its reference in :mod:`dualarm_env.control.projection`: ``rates_name(inp, a) -> (u_ff, u_fb,
   damped)``, the feed-forward and feedback parts of the command ``s u_ff + u_fb`` (12,) [rad/s]
   from the action ``a`` (the pipeline ``projection.joint_rates`` adds the bounds and the scale);
2. its kernel branch in :func:`dualarm_env.control.kernels.joint_rates`: a new constant
   ``KERNEL_NAME`` (the next free number) and ``elif mode == KERNEL_NAME:`` filling ``u_ff``,
   ``u_fb`` and ``damped`` with the reference's arithmetic, compiled;
3. its entry below, side by side with the others;
4. a row in the action table of ``DualArmCarryEnv``'s docstring (its ``meaning``; a test holds the
   two together). ``tests/test_modes.py`` then checks the new entry like every other: the env's
   action space, the kernel branch it runs and the kernel against the reference on seeded
   states; add a test of what is particular to the mode (``tests/test_projection.py``).

A scripted policy lists the modes it drives in its ``supported_modes``; the random policy drives
every registered one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dualarm_env.control import kernels
from dualarm_env.control import projection as P

__all__ = ["ActionMode", "ACTION_MODES", "MODE_NAMES"]


@dataclass(frozen=True)
class ActionMode:
    """One action parametrisation: the action ``a`` in ``Box(-1, 1, (size,))`` and how it becomes
    both arms' joint rates."""

    name: str  # the env's action_mode
    size: int  # entries of the action
    kernel_id: int  # its branch of kernels.joint_rates (kernels.KERNEL_*)
    #: numpy reference of the branch: ``(inputs, a) -> (u_ff, u_fb, damped)`` (projection.rates_*)
    reference: Callable[[P.ProjectionInputs, np.ndarray], tuple[np.ndarray, np.ndarray, bool]]
    #: whether the branch reads ``G(r) J_l``, the left chain's Jacobian at the right tool point
    #: (the env computes it only then)
    needs_left_jacobian_at_right_tool: bool
    #: the env parameters that give action 1 its physical size (its bounds: ``+-`` these)
    scaled_by: tuple[str, ...]
    #: what the action means: the mode's row in the env docstring's action table
    meaning: str


ACTION_MODES: dict[str, ActionMode] = {
    m.name: m
    for m in (
        ActionMode(
            "master",
            6,
            kernels.KERNEL_MASTER,
            P.rates_master,
            True,
            ("max_joint_speed",),
            "master joint rates ``qd_l = v a``; slave ``qd_r = J_r^+ (G(r) J_l qd_l + k e)``",
        ),
        ActionMode(
            "object",
            6,
            kernels.KERNEL_OBJECT,
            P.rates_object,
            True,
            ("max_object_speed", "max_object_angular_speed"),
            "object twist: linear ``max_object_speed a[:3]`` [m/s], angular ``max_object_angular_speed a[3:]`` "
            "[rad/s], world frame; both arms follow through their Jacobians",
        ),
        ActionMode(
            "projected",
            12,
            kernels.KERNEL_PROJECTED,
            P.rates_projected,
            True,
            ("max_joint_speed",),
            "both arms' rates ``v a``, projected onto the closest rates (Euclidean metric on joint rates [rad/s]) "
            "that satisfy ``G(r) J_l qd_l - J_r qd_r = -k e``",
        ),
        ActionMode(
            "free",
            12,
            kernels.KERNEL_FREE,
            P.rates_free,
            False,
            ("max_joint_speed",),
            "both arms' rates ``v a``, no projection (the ablation)",
        ),
    )
}

#: The registered names, in registry order (``params.ACTION_MODES``, the env's ``action_mode`` choices).
MODE_NAMES: tuple[str, ...] = tuple(ACTION_MODES)
