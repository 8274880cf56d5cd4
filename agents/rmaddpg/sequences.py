"""Sequence replay for R-MADDPG (R2D2-style, an option beyond the paper): small pure unroll helpers.

The paper trains on single transitions with the memories stored when they were collected, which go stale
as the networks change. Sequence replay (Kapturowski et al., R2D2) samples windows of ``burn_in + L``
consecutive steps of one env (:meth:`~agents.rmaddpg.buffers.RecurrentReplayBuffer.sample_sequences`),
starts every network from the memories stored at the window's first step, runs the first ``burn_in`` steps
without gradient to refresh them, and computes the losses of Eqs. (12)–(13) on the last ``L`` steps, with
back-propagation through time in the actors' loss. Choices written down here:

* The critic's memory advances on the *stored* joint actions (it values what was done); the actors'
  memories advance on their own, fresh, noiseless outputs (the scout's on the received symbol of the
  guide's current message, ``m̂ = P(m̃) + z``), so in the actors' loss the guide's gradient reaches earlier
  steps through the scout's memory as well as through the channel at each step.
* The target networks unroll the same way from the same stored memories; Eq. (12)'s target for step t uses
  the target memories after step t and the stored next observation (the terminal one where the episode
  ended), so time-outs bootstrap as in single-transition replay.
* Where a new episode begins inside a window (``starts``) every memory is reset to zero before the step.

Shapes: T steps in a window, B windows, G = ``gru_size``, C = ``n_critics``; observations of one step are
the dicts of :meth:`~agents.rmaddpg.policies.RMADDPGPolicy.critic`.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from agents.rmaddpg.buffers import RecurrentReplaySamples, split_memories
from agents.rmaddpg.policies import Hidden, RMADDPGPolicy


class Unrolled(NamedTuple):
    """What one pass over steps of the windows gives (each stacked over those steps, first axis T')."""

    actions: torch.Tensor  # (T', B, A) the actors' joint actions ((0, B, A) when the actors did not run)
    values: torch.Tensor  # (T', B, C) the critics' values of the stored actions ((0, B, C) likewise)
    before: Hidden  # the memories before each step: b₁, b₂ (T', B, G), h (T', B, C·G)
    after: Hidden  # the memories after each step, the same shapes


def step_obs(d: RecurrentReplaySamples, t: int, nxt: bool = False) -> dict[str, torch.Tensor]:
    """The observations (or the next observations) of step ``t`` of every window, ``(B, ·)`` each.

    :param d: windows from ``sample_sequences``. :param t: the step. :param nxt: the next observations.
    """
    obs = d.next_obs if nxt else d.obs
    return {key: value[t] for key, value in obs.items()}


def flat_obs(d: RecurrentReplaySamples, start: int, nxt: bool = False) -> dict[str, torch.Tensor]:
    """The (next) observations of steps ``start …`` of every window as one batch, ``((T − start)·B, ·)``.

    :param d: windows. :param start: the first step. :param nxt: the next observations.
    """
    obs = d.next_obs if nxt else d.obs
    return {key: value[start:].flatten(0, 1) for key, value in obs.items()}


def first_memories(d: RecurrentReplaySamples) -> Hidden:
    """The memories stored at each window's first step: b₁, b₂ ``(B, G)`` and h ``(B, C·G)``.

    :param d: windows; ``d.hidden`` is ``(T, B, 2 + C, G)``.
    """
    return Hidden(*split_memories(d.hidden[0]))


def reset(memory: Hidden, start: torch.Tensor) -> Hidden:
    """Zero the memories of the windows where a new episode begins: ``start`` ``(B,)`` is 1 there.

    :param memory: b₁, b₂, h, each ``(B, ·)``. :param start: ``(B,)`` floats in {0, 1}.
    """
    keep = (1.0 - start).unsqueeze(1)
    return Hidden(*(m * keep for m in memory))


def unroll(
    policy: RMADDPGPolicy,
    d: RecurrentReplaySamples,
    memory: Hidden,
    steps: range,
    target: bool = False,
    actors: bool = True,
    critics: bool = True,
) -> Unrolled:
    """Run the actors (on their own outputs) and the critics (on the stored actions) over ``steps``.

    Gradients flow through time wherever the caller has them enabled. A part that does not run keeps its
    memories as they were given.

    :param policy: the networks. :param d: windows. :param memory: the memories before ``steps[0]``.
    :param steps: consecutive steps of the windows. :param target: unroll the target networks.
    :param actors: run the guide, channel and scout. :param critics: run the critics.
    :return: the actions, values and the memories before and after each step.
    """
    actions, values, before, after = [], [], [], []
    for t in steps:
        if t > 0:
            memory = reset(memory, d.starts[t])  # type: ignore[index]
        before.append(memory)
        obs = step_obs(d, t)
        b1, b2, h = memory
        if actors:
            action, b1, b2 = policy.joint_actor(obs, b1, b2, target=target)
            actions.append(action)
        if critics:
            q, h = policy.critic_values(obs, d.actions[t], h, target=target)
            values.append(q)
        memory = Hidden(b1, b2, h)
        after.append(memory)

    def stack(parts: list[torch.Tensor], width: int) -> torch.Tensor:
        return torch.stack(parts) if parts else d.actions.new_empty((0, d.actions.shape[1], width))

    def stack_memories(memories: list[Hidden]) -> Hidden:
        return Hidden(*(torch.stack(parts) for parts in zip(*memories, strict=True)))

    return Unrolled(
        stack(actions, d.actions.shape[-1]),
        stack(values, policy.n_critics),
        stack_memories(before),
        stack_memories(after),
    )
