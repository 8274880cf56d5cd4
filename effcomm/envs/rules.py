"""The rules of one step of the guide–scout game (paper Sec. III), in one place.

Every face of the game (the batched :class:`~effcomm.envs.game.GuideScoutGame`, the Gymnasium env and
the SB3 vector env built on it, and the differentiable torch unroll used for warm starts in
``agents/``) applies these functions, so the context bit, the move, the arrival test and the reward of
Eqs. (9)–(11) are written once. They work per axis and take the array namespace ``xp`` (``numpy``, the
default, or ``torch``): the functions used (``abs``, ``maximum``, ``clip``, ``log``, ``where``) have the
same names and meaning in both, so the torch face is differentiable where the rules are (positions and
the distance term of the reward) and the core never imports torch.

The channel itself, ``m̂ = P(m) + z``, lives in :mod:`effcomm.channel` (numpy and torch faces).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The scout has arrived when ``‖g − p‖∞ ≤ ARRIVAL_RADIUS`` (the treasure is on the integer grid, the
#: scout's position is continuous: arriving means standing in the treasure's cell).
ARRIVAL_RADIUS = 0.5
#: Reward for arriving (Eq. 10); the distance term is scaled so that an episode sums to at most this.
ARRIVAL_REWARD = 10.0


def linf(ux: Any, uy: Any, xp: Any = np) -> Any:
    """``max(|u_x|, |u_y|)``, the l∞ norm of per-axis arrays.

    :param ux: x components. :param uy: y components. :param xp: array namespace (numpy or torch).
    """
    return xp.maximum(xp.abs(ux), xp.abs(uy))


def context_bit(dist_inf: Any, k: float, context: bool = True) -> Any:
    """ξ = 1{‖g − p‖∞ ≤ k/2} (paper Sec. III); all False when the scout has no context (ablation).

    :param dist_inf: ``‖g − p‖∞`` per episode. :param k: maximum step size.
    :param context: whether the scout observes ξ at all.
    """
    inside = dist_inf <= k / 2.0
    return inside if context else inside & False


def arrived(dist_inf: Any) -> Any:
    """Termination (Eq. 10's indicator): ``‖g − p‖∞ ≤ ARRIVAL_RADIUS``. :param dist_inf: ``‖g − p‖∞``."""
    return dist_inf <= ARRIVAL_RADIUS


def move(p: Any, a: Any, k: float, size: float, xp: Any = np) -> Any:
    """One axis of the move: ``clip(p + clip(a, −k, k), 0, size)`` (the step is at most k per axis and
    the scout stays in the world).

    :param p: positions. :param a: requested steps in world units. :param k: maximum step.
    :param size: world size along this axis (H or W). :param xp: array namespace.
    """
    q = p + xp.clip(a, -k, k)
    if xp is np:  # the evaluator's hot path: clip in place (torch's out= would cut the gradient)
        return np.clip(q, 0.0, size, out=q)
    return xp.clip(q, 0.0, size)


def shaping_reward(ux: Any, uy: Any, steps_max: int, terminated: Any, xp: Any = np) -> Any:
    """Eqs. (9)–(11): ``r = 10·1{arrived} − (10/steps_max)·log(‖u‖₁ + 1)``.

    ``u`` is the displacement of Eq. (11), measured after or before the move as
    :attr:`~effcomm.envs.config.GuideScoutConfig.reward_distance` says.

    :param ux: x component of ``u = g − p``. :param uy: y component.
    :param steps_max: episode length limit. :param terminated: arrival flags.
    :param xp: array namespace.
    """
    r_dist = -(ARRIVAL_REWARD / steps_max) * xp.log(xp.abs(ux) + xp.abs(uy) + 1.0)
    return xp.where(terminated, r_dist + ARRIVAL_REWARD, r_dist)
