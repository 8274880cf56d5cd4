"""R-MADDPG networks: recurrent guide and scout actors, a differentiable channel, a recurrent critic.

Shapes follow Table I: every network is ``Linear 64 → Linear 64 → GRUCell 64`` with leaky-ReLU hidden
activations, followed by a linear head; the actors' heads end in ``tanh``.

* Guide actor π_θ1(o₁, b₁): o₁ = (p, g), normalized inside the network by the world size (plus the
  displacement g − p in world and step units, a fixed function of o₁); its two tanh outputs are mapped
  smoothly into the unit disk (|m| ≤ 1, the per-use power constraint of Sec. III). On a binary channel
  (``bsc`` / ``bec``) it has ``bits`` tanh outputs, the reals whose signs are sent.
* Channel: :class:`effcomm.torch_channel.ChannelLayer` built from the environment's channel: exactly
  ``Channel.apply(m, realisation, xp=torch)`` with the realisation the observation carries (the noise z,
  ``obs["noise"]``, already scaled by the environment's σ_z; the gain ``obs["h"]`` on Rayleigh; the mask
  ``obs["flips"]`` / ``obs["erasures"]`` on a binary channel), so that gradients flow from the scout back
  into the guide (Eq. 13). The policy holds no SNR: the environment owns the channel.
* Scout actor π_θ2(o₂, b₂): o₂ = (m̂, p normalized, ξ) — structurally never g; m̂ is (Re m̂, Im m̂), or
  the ``bits`` received values of a binary channel; on Rayleigh with receiver CSI (``csi=True``, and only
  then) o₂ also holds the gain (Re h, Im h) after m̂. With ``context=False`` ξ is not an input (the
  paper's ablation). Its tanh output is ``a/k``, i.e. the step ``a ∈ [−k, k]²`` in units of k (the env's
  action convention).
* Critic Q_φ(s, m, a, h) (Eq. 12): the full state (p, g, the same displacement features, ξ) and both
  agents' actions, with its own GRU memory h. On Rayleigh the state includes the channel's gain
  (Re h, Im h), with or without receiver CSI: the critic is centralized (it is used only in training), and
  the gain is part of the state the return depends on (a block-fading gain holds for the whole episode
  and sets how well every later message is received). It does not read the per-step noise z or the
  binary masks: they are drawn afresh every step, and their effect on this step is in the actions it
  values (``critic_mhat`` adds the received m̂ itself). With ``n_critics=2`` (TD3's clipped double-Q, an option
  beyond the paper) a second critic of the same shape reads the same input; h is then both critics'
  memories side by side, ``(n, 2·gru_size)``.
* SNR-conditioned variant: when the observation space has ``"snr_db"`` (``GuideScoutConfig.observe_snr``),
  the episode's SNR, divided by :data:`SNR_SCALE`, is one more input of the guide, the scout and the
  critic (a system parameter both ends may know; the scout still never sees g or z). Checkpoints whose
  space lacks it are built, and play, exactly as before.

How the policy knows its channel: the ``channel`` keyword (:func:`effcomm.torch_channel.channel_spec`
of the environment's channel: ``name`` and ``fading``/``csi`` or ``bits``/``pb``), which
:class:`~agents.rmaddpg.RMADDPG` fills in from the env's config and which is saved with the checkpoint
(CSI cannot be read from the observation space; the space is checked against it). A checkpoint without it
is an AWGN policy (the paper's).

Hidden states are ``(n, gru_size)`` tensors; a GRU step returns the new state, which is also the input of
the head (the GRU output *is* its state).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from effcomm.torch_channel import RELAXATIONS, ChannelLayer, channel_from_spec, channel_spec, project_disk

#: The SNR feature is ``snr_db / SNR_SCALE`` (about [−1, 0.5] over Fig. 1's −10 … 5 dB).
SNR_SCALE = 10.0


class RecurrentNet(nn.Module):
    """``Linear → LReLU → Linear → LReLU → GRUCell → Linear (→ tanh)`` (Table I).

    :param in_dim: input features.
    :param out_dim: outputs of the head.
    :param net_arch: widths of the feed-forward layers before the GRU cell.
    :param gru_size: width of the GRU cell (= size of the memory b or h).
    :param squash: apply tanh to the head (actors) or not (critic).
    :param negative_slope: leaky-ReLU slope.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        net_arch: tuple[int, ...] = (64, 64),
        gru_size: int = 64,
        squash: bool = True,
        negative_slope: float = 0.01,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        last = in_dim
        for width in net_arch:
            layers += [nn.Linear(last, width), nn.LeakyReLU(negative_slope)]
            last = width
        self.mlp = nn.Sequential(*layers)
        self.gru = nn.GRUCell(last, gru_size)
        self.head = nn.Linear(gru_size, out_dim)
        self.squash = squash
        self.gru_size = gru_size

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step: :param x: ``(n, in_dim)``. :param h: ``(n, gru_size)`` memory. Returns (out, new h)."""
        h_new = self.gru(self.mlp(x), h)
        out = self.head(h_new)
        return (torch.tanh(out) if self.squash else out), h_new


def square_to_disk(u: torch.Tensor) -> torch.Tensor:
    """Smooth bijection of ``[-1, 1]²`` onto the unit disk (elliptical grid mapping).

    ``(x, y) ↦ (x·√(1 − y²/2), y·√(1 − x²/2))``; corners map to |m| = 1, so the guide can use full power.

    :param u: ``(..., 2)`` tanh outputs.
    """
    x, y = u[..., 0], u[..., 1]
    return torch.stack((x * torch.sqrt(1.0 - 0.5 * y * y), y * torch.sqrt(1.0 - 0.5 * x * x)), dim=-1)


class Hidden(NamedTuple):
    """Memories of one step: guide b₁, scout b₂ ``(n, gru_size)``, critic h ``(n, n_critics·gru_size)``."""

    b1: torch.Tensor
    b2: torch.Tensor
    h: torch.Tensor


class RMADDPGPolicy(BasePolicy):
    """Guide actor, scout actor and centralized critic, with target copies of all three.

    :param observation_space: the env's Dict space (``guide``, ``scout``, ``noise``, and ``snr_db`` for
        an SNR-conditioned policy: the networks then take the SNR feature too).
    :param action_space: ``Box(-1, 1, (4,))`` = (Re m, Im m, a_x/k, a_y/k).
    :param lr_schedule: learning rate schedule (both optimizers).
    :param height: world size H (positions are divided by it); default: from the observation space.
    :param width: world size W; default: from the observation space.
    :param k: the scout's maximum step (for the displacement features); default ``max(H, W)/16``.
    :param snr_db: ignored (checkpoints written before the environment owned the channel store it).
    :param context: whether the scout receives ξ (False: the no-context ablation).
    :param critic_mhat: also feed the critic the received symbol m̂ (Eq. 12's o₂ includes it; False:
        the critic sees the state and both actions only).
    :param channel_gradient: let the critic's gradient reach the guide through the scout and the
        differentiable channel (Eq. 13; the paper). False stops it at the channel
        (:class:`~effcomm.torch_channel.ChannelLayer` ``gradient=False``): the guide then learns only from
        the critic's direct dependence on m (the joint action), and a warm start through the unrolled game
        does not train it at all.
    :param channel: the environment's channel as :func:`effcomm.torch_channel.channel_spec` (None: AWGN);
        checked against the observation space.
    :param binary_relaxation: the binary channels' gradient through the sign, ``"gumbel"`` (the default: a
        relaxed channel with temperature, see :mod:`effcomm.torch_channel`) or ``"ste"`` (straight-through,
        the identity's). The forward value is the game's m̂ either way. Unused on complex channels. The
        default is the one whose warm start learned faster on the small world's 8-bit BSC at the same end
        point (``docs/results/learners/channels-small.md``).
    :param gumbel_temperature: τ of the ``gumbel`` relaxation.
    :param n_critics: 1 (the paper) or 2 (TD3's clipped double-Q: Eq. 12's target takes the smaller of
        the two target critics' values, both critics regress on it, the actors follow the first).
    :param net_arch: feed-forward widths before each GRU cell (Table I: ``[64, 64]``).
    :param gru_size: GRU cell width (Table I: 64).
    :param negative_slope: leaky-ReLU slope.
    :param optimizer_class: optimizer for actors and critic.
    :param optimizer_kwargs: its keyword arguments (default for Adam: ``{"fused": True}``, one fused
        kernel per step instead of a loop over the parameter tensors; same maths).
    :param normalize_images: unused (SB3 signature).
    """

    world: torch.Tensor

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        height: float | None = None,
        width: float | None = None,
        k: float | None = None,
        snr_db: float | None = None,
        context: bool = True,
        critic_mhat: bool = False,
        channel_gradient: bool = True,
        channel: dict[str, Any] | None = None,
        binary_relaxation: str = "gumbel",
        gumbel_temperature: float = 0.5,
        n_critics: int = 1,
        net_arch: list[int] | tuple[int, ...] = (64, 64),
        gru_size: int = 64,
        negative_slope: float = 0.01,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = False,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=(
                {"fused": True}
                if optimizer_kwargs is None and optimizer_class is torch.optim.Adam
                else optimizer_kwargs
            ),
            squash_output=True,
            normalize_images=normalize_images,
        )
        guide_space = observation_space["guide"]
        assert isinstance(guide_space, spaces.Box)
        high = guide_space.high
        self.height = float(height if height is not None else high[0])
        self.width = float(width if width is not None else high[1])
        self.k = float(k if k is not None else max(self.height, self.width) / 16.0)
        self.context = bool(context)
        self.critic_mhat = bool(critic_mhat)
        if not isinstance(channel_gradient, bool):
            raise ValueError(f"channel_gradient must be true or false, got {channel_gradient!r}")
        self.channel_gradient = channel_gradient
        if n_critics not in (1, 2) or isinstance(n_critics, bool):
            raise ValueError(f"n_critics must be 1 (the paper) or 2 (clipped double-Q), got {n_critics!r}")
        self.n_critics = int(n_critics)
        self.net_arch = tuple(int(w) for w in net_arch)
        self.gru_size = int(gru_size)
        self.negative_slope = float(negative_slope)
        #: The networks take the episode's SNR (the observation space has ``snr_db``).
        self.observe_snr = "snr_db" in observation_space.spaces
        self.register_buffer("world", torch.tensor([self.height, self.width], dtype=torch.float32))
        #: The environment's channel (its stored parameters; the layer's numbers need no SNR).
        self.channel_model = channel_from_spec(channel)
        self.channel_spec = channel_spec(self.channel_model)
        if binary_relaxation not in RELAXATIONS:
            raise ValueError(
                f"binary_relaxation must be one of {', '.join(RELAXATIONS)}, got {binary_relaxation!r}"
            )
        self.binary_relaxation = binary_relaxation
        self.gumbel_temperature = float(gumbel_temperature)
        #: The observation's realisation entry (``noise``, ``flips`` or ``erasures``) and the message width.
        self.realisation_key = self.channel_model.realisation_key
        self.message_dim = self.channel_model.bits or 2
        #: The observation has the fading gain ``h`` (Rayleigh); the scout reads it only with CSI.
        self.fading = self.channel_model.fading is not None
        self.scout_reads_h = self.fading and self.channel_model.csi
        self._check_space(observation_space, action_space)

        def net(in_dim: int, out_dim: int, squash: bool) -> RecurrentNet:
            return RecurrentNet(in_dim, out_dim, self.net_arch, self.gru_size, squash, self.negative_slope)

        # Input widths read from the spaces through the feature maps (o₁ → state features; o₂ = (m̂, p, ξ)).
        guide_dim = int(guide_space.shape[0])
        scout_space = observation_space["scout"]
        state_in = int(self.state_features(torch.zeros((1, guide_dim))).shape[1])
        mhat_dim = self.message_dim
        guide_in = state_in
        h0 = torch.zeros((1, 2)) if self.scout_reads_h else None
        scout_in = int(
            self.scout_features(
                torch.zeros((1, mhat_dim)), torch.zeros((1, 2)), torch.zeros((1, 1)), h0
            ).shape[1]
        )
        critic_in = state_in + 1 + int(action_space.shape[0]) + (mhat_dim if self.critic_mhat else 0)
        critic_in += 2 if self.fading else 0
        if self.observe_snr:
            snr_in = int(self.snr_features(torch.zeros((1, 1))).shape[1])
            guide_in, scout_in, critic_in = guide_in + snr_in, scout_in + snr_in, critic_in + snr_in
        assert scout_space.shape is not None and scout_space.shape[0] == 3, (
            "scout observation is (p_x, p_y, ξ)"
        )
        self.guide_net = net(guide_in, mhat_dim, True)
        self.scout_net = net(scout_in, 2, True)
        self.critic_net = net(critic_in, 1, False)
        self.guide_target = net(guide_in, mhat_dim, True)
        self.scout_target = net(scout_in, 2, True)
        self.critic_target = net(critic_in, 1, False)
        if self.n_critics == 2:
            self.critic_net_2 = net(critic_in, 1, False)
            self.critic_target_2 = net(critic_in, 1, False)
        for online, target in self.target_pairs():
            target.load_state_dict(online.state_dict())
            target.requires_grad_(False)
        self.channel = ChannelLayer(
            gradient=self.channel_gradient,
            channel=None if self.channel_spec["name"] == "awgn" else self.channel_model,
            relaxation=self.binary_relaxation,
            temperature=self.gumbel_temperature,
        )
        self._build(lr_schedule)

    def _check_space(self, observation_space: spaces.Dict, action_space: spaces.Box) -> None:
        """One-line ``ValueError`` where the spaces are not those of the policy's channel (its realisation
        entry and width, ``h`` exactly on a fading channel, the action's width)."""
        keys = set(observation_space.spaces)
        space = observation_space.spaces.get(self.realisation_key)
        width = 2 if self.realisation_key == "noise" else self.message_dim
        what = self.channel_model.describe()
        if space is None or space.shape != (width,):
            raise ValueError(
                f"the policy's channel is {what} but the observation space has no {self.realisation_key!r} "
                f"entry of width {width} (entries: {', '.join(sorted(keys))}); give the env's channel"
            )
        if ("h" in keys) != self.fading:
            raise ValueError(
                f"the policy's channel is {what} but the observation space "
                f"{'has' if 'h' in keys else 'has no'} fading gain 'h'; give the env's channel"
            )
        if action_space.shape != (self.message_dim + 2,):
            raise ValueError(
                f"the policy's channel is {what}: the joint action has {self.message_dim + 2} entries, "
                f"the action space {action_space.shape}"
            )

    def _build(self, lr_schedule: Schedule) -> None:
        actor_params = [*self.guide_net.parameters(), *self.scout_net.parameters()]
        self.actor_optimizer = self.optimizer_class(  # type: ignore[call-arg]
            actor_params, lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic_optimizer = self.optimizer_class(  # type: ignore[call-arg]
            [q for net in self.critics() for q in net.parameters()],
            lr=lr_schedule(1),
            **self.optimizer_kwargs,
        )

    def critics(self, target: bool = False) -> list[RecurrentNet]:
        """The online (or target) critics, first the one the actors follow."""
        if target:
            return [self.critic_target, *([self.critic_target_2] if self.n_critics == 2 else [])]
        return [self.critic_net, *([self.critic_net_2] if self.n_critics == 2 else [])]

    def target_pairs(self) -> list[tuple[nn.Module, nn.Module]]:
        """(online, target) network pairs for the soft update θ⁻ ← τθ + (1 − τ)θ⁻."""
        return [
            (self.guide_net, self.guide_target),
            (self.scout_net, self.scout_target),
            *zip(self.critics(), self.critics(target=True), strict=True),
        ]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            height=self.height,
            width=self.width,
            k=self.k,
            context=self.context,
            critic_mhat=self.critic_mhat,
            channel_gradient=self.channel_gradient,
            channel=dict(self.channel_spec),
            binary_relaxation=self.binary_relaxation,
            gumbel_temperature=self.gumbel_temperature,
            n_critics=self.n_critics,
            net_arch=list(self.net_arch),
            gru_size=self.gru_size,
            negative_slope=self.negative_slope,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            lr_schedule=self._dummy_schedule,
        )
        return data

    # -- features --------------------------------------------------------------------------------
    def state_features(self, guide_obs: torch.Tensor) -> torch.Tensor:
        """o₁ = (p, g) → (p, g scaled to [−1, 1], (g − p)/world, clip((g − p)/k, ±1)): ``(n, 8)``.

        :param guide_obs: ``(n, 4)`` = (p_x, p_y, g_x, g_y) in world units.
        """
        p, g = guide_obs[:, 0:2], guide_obs[:, 2:4]
        d = g - p
        scaled = (2.0 * p / self.world - 1.0, 2.0 * g / self.world - 1.0)
        return torch.cat((*scaled, d / self.world, torch.clamp(d / self.k, -1, 1)), dim=1)

    def scout_features(
        self, mhat: torch.Tensor, p: torch.Tensor, xi: torch.Tensor, h: torch.Tensor | None = None
    ) -> torch.Tensor:
        """o₂ = (Re m̂, Im m̂, p scaled to [−1, 1], ξ): ``(n, 5)`` (``(n, 4)`` without context); a binary
        channel's ``bits`` received values in place of (Re m̂, Im m̂); with receiver CSI (Re h, Im h) after m̂.

        :param mhat: ``(n, 2)`` (or ``(n, bits)``) received symbol. :param p: ``(n, 2)`` position.
        :param xi: ``(n, 1)``. :param h: ``(n, 2)`` the gain the scout is told (CSI only; else unused).
        :raises ValueError: a policy with CSI given no h.
        """
        parts = [mhat]
        if self.scout_reads_h:
            if h is None:
                raise ValueError("this scout reads the fading gain (receiver CSI): give h (obs['h'])")
            parts.append(h.to(mhat.dtype))
        parts.append(2.0 * p / self.world - 1.0)
        if self.context:
            parts.append(xi)
        return torch.cat(parts, dim=1)

    def snr_features(self, snr_db: torch.Tensor) -> torch.Tensor:
        """The SNR input of an SNR-conditioned policy: ``snr_db / SNR_SCALE``, ``(n, 1)``.

        :param snr_db: ``(n, 1)`` (or ``(n,)``) SNRs in dB.
        """
        return snr_db.reshape(-1, 1) / SNR_SCALE

    def _with_snr(self, x: torch.Tensor, snr_db: torch.Tensor | None) -> torch.Tensor:
        """``x`` with the SNR feature appended when the policy observes the SNR (else ``x``)."""
        if not self.observe_snr:
            return x
        if snr_db is None:
            raise ValueError(
                "this policy is SNR-conditioned: it needs the episode's SNR (obs['snr_db'], an env with "
                "observe_snr=True)"
            )
        return torch.cat((x, self.snr_features(snr_db.to(x.dtype))), dim=1)

    # -- agents ----------------------------------------------------------------------------------
    def guide(
        self,
        guide_obs: torch.Tensor,
        b1: torch.Tensor,
        target: bool = False,
        snr_db: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """π_θ1(o₁, b₁): message ``m`` ``(n, 2)`` inside the unit disk (a binary channel's ``(n, bits)``
        reals in [−1, 1]), and the new memory b₁.

        :param guide_obs: ``(n, 4)`` = (p, g). :param b1: ``(n, gru)``. :param target: use θ1⁻.
        :param snr_db: ``(n, 1)`` episode SNRs in dB (required by an SNR-conditioned policy, else unused).
        """
        x = self._with_snr(self.state_features(guide_obs), snr_db)
        out, b1_new = (self.guide_target if target else self.guide_net)(x, b1)
        if self.channel_model.bits:
            return out, b1_new
        return square_to_disk(out), b1_new

    def scout(
        self,
        mhat: torch.Tensor,
        scout_obs: torch.Tensor,
        b2: torch.Tensor,
        target: bool = False,
        snr_db: torch.Tensor | None = None,
        h: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """π_θ2(o₂, b₂): step ``a/k`` ``(n, 2)`` in ``[−1, 1]²`` and the new memory b₂. Never sees g.

        :param mhat: ``(n, 2)`` received symbol (``(n, bits)`` on a binary channel).
        :param scout_obs: ``(n, 3)`` = (p, ξ) from the env. :param b2: ``(n, gru)``. :param target: use θ2⁻.
        :param snr_db: ``(n, 1)`` episode SNRs in dB (required by an SNR-conditioned policy, else unused).
        :param h: ``(n, 2)`` the fading gain, read by a scout with receiver CSI only.
        """
        x = self._with_snr(self.scout_features(mhat, scout_obs[:, 0:2], scout_obs[:, 2:3], h), snr_db)
        return (self.scout_target if target else self.scout_net)(x, b2)

    def critic(
        self,
        obs: dict[str, torch.Tensor],
        action: torch.Tensor,
        h: torch.Tensor,
        target: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_φ(s, m, a, h) (Eq. 12): the first critic's ``(n,)`` values and the new memory h of all critics.

        The input is the full state (p, g and the displacement features, ξ), both agents' actions and,
        with ``critic_mhat``, the received symbol m̂ = P(m) + z that Eq. (12)'s o₂ contains.

        :param obs: ``guide`` ``(n, 4)`` = (p, g), ``scout`` ``(n, 3)`` = (p, ξ), ``noise`` ``(n, 2)`` = z
            (and ``snr_db`` ``(n, 1)`` for an SNR-conditioned policy).
        :param action: ``(n, 4)`` = (m, a/k). :param h: ``(n, n_critics·gru)``. :param target: use φ⁻.
        """
        q, h_new = self.critic_values(obs, action, h, target)
        return q[:, 0], h_new

    def critic_values(
        self,
        obs: dict[str, torch.Tensor],
        action: torch.Tensor,
        h: torch.Tensor,
        target: bool = False,
        first_only: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Every critic's value, ``(n, n_critics)``, and their new memories ``(n, n_critics·gru)``.

        :param obs: as :meth:`critic`. :param action: ``(n, 4)``. :param h: ``(n, n_critics·gru)``.
        :param target: use the target critics. :param first_only: evaluate the first critic alone (its
            value ``(n, 1)`` and memory ``(n, gru)``: the actors' loss needs nothing else).
        """
        parts = [self.state_features(obs["guide"]), obs["scout"][:, 2:3], action]
        if self.critic_mhat:
            m, z, gain = action[:, : self.message_dim], obs[self.realisation_key], obs.get("h")
            parts.append(self.channel(m, z) if gain is None else self.channel(m, z, gain))
        if self.fading:
            parts.append(obs["h"])
        x = self._with_snr(torch.cat(parts, dim=1), obs.get("snr_db"))
        nets = self.critics(target)[: 1 if first_only else None]
        if len(nets) == 1:
            return nets[0](x, h[:, : self.gru_size])
        outs = [net(x, h_i) for net, h_i in zip(nets, h.split(self.gru_size, dim=1), strict=True)]
        return torch.cat([q for q, _ in outs], dim=1), torch.cat([m for _, m in outs], dim=1)

    def joint_actor(
        self,
        obs: dict[str, torch.Tensor],
        b1: torch.Tensor,
        b2: torch.Tensor,
        target: bool = False,
        sigma: float = 0.0,
        generator: np.random.Generator | None = None,
        smoothing: tuple[float, float] = (0.0, 0.5),
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Guide → channel (with the env's realisation) → scout; returns the joint action ``(n, 4)`` (a
        binary channel's ``(n, bits + 2)``), b₁', b₂'.

        With ``sigma > 0`` the exploration noise of Eq. (14), ``w ~ N(0, σ²)``, is added to both agents'
        actions *before* the scout observes the message (so m̂ is what the env will deliver): the noisy
        message is clipped to the action box and projected onto the unit disk as the env does, and the
        noisy step is clipped to ``[−1, 1]``. ``smoothing = (std, clip)`` with ``std > 0`` adds TD3's
        target-policy smoothing noise ``clip(N(0, std²), ±clip)`` the same way (torch's generator).

        :param obs: tensors ``guide`` ``(n, 4)``, ``scout`` ``(n, 3)``, ``noise`` ``(n, 2)`` (and
            ``snr_db`` ``(n, 1)`` for an SNR-conditioned policy).
        :param b1: guide memory. :param b2: scout memory. :param target: use the target actors.
        :param sigma: exploration noise standard deviation. :param generator: numpy RNG for the noise.
        :param smoothing: target-policy smoothing ``(std, clip)``.
        """
        snr_db = obs.get("snr_db")
        m, b1_new = self.guide(obs["guide"], b1, target, snr_db=snr_db)
        d = self.message_dim
        w: torch.Tensor | None = None
        if sigma > 0.0:
            assert generator is not None, "exploration noise needs a generator"
            w = sigma * torch.from_numpy(
                generator.standard_normal((m.shape[0], d + 2)).astype(np.float32)
            ).to(m.device)
        elif smoothing[0] > 0.0:
            w = torch.clamp(
                smoothing[0] * torch.randn((m.shape[0], d + 2), device=m.device), -smoothing[1], smoothing[1]
            )
        if w is not None:
            m = torch.clamp(m + w[:, 0:d], -1.0, 1.0)
            if not self.channel_model.bits:
                m = project_disk(m)
        h = obs.get("h")
        # (An AWGN policy calls its channel layer with the noise alone, as before channels were named.)
        mhat = (
            self.channel(m, obs[self.realisation_key])
            if h is None
            else self.channel(m, obs[self.realisation_key], h)
        )
        a, b2_new = self.scout(mhat, obs["scout"], b2, target, snr_db=snr_db, h=h)
        if w is not None:
            a = torch.clamp(a + w[:, d : d + 2], -1.0, 1.0)
        return torch.cat((m, a), dim=1), b1_new, b2_new

    def initial_hidden(self, n: int) -> Hidden:
        """Zero memories for ``n`` new episodes."""
        z = torch.zeros((n, self.gru_size), device=self.device)
        return Hidden(z, z.clone(), torch.zeros((n, self.n_critics * self.gru_size), device=self.device))

    # -- SB3 API ---------------------------------------------------------------------------------
    def obs_keys(self) -> tuple[str, ...]:
        """The observation entries the networks read: ``guide``, ``scout``, the channel's realisation
        (``noise``, or ``flips`` / ``erasures``), ``h`` on a fading channel, ``snr_db`` when
        SNR-conditioned."""
        keys = ("guide", "scout", self.realisation_key, *(("h",) if self.fading else ()))
        return (*keys, "snr_db") if self.observe_snr else keys

    def _obs_tensors(self, observation: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """Batched float32 tensors of the entries of :meth:`obs_keys`.

        :raises ValueError: an SNR-conditioned policy given an observation without ``snr_db``.
        """
        if self.observe_snr and "snr_db" not in observation:
            raise ValueError(
                "this policy is SNR-conditioned: the observation has no 'snr_db' (make the env with "
                "observe_snr=True, e.g. GuideScoutConfig(snr_db=..., observe_snr=True))"
            )
        out = {}
        for key in self.obs_keys():
            value = np.asarray(observation[key], dtype=np.float32)
            space = self.observation_space[key]  # type: ignore[index]
            width = space.shape[0]
            out[key] = torch.as_tensor(value.reshape(-1, width), device=self.device)
        return out

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> torch.Tensor:
        """Stateless action (zero memories), for SB3 internals; use :meth:`predict` with ``state``."""
        assert isinstance(observation, dict)
        hid = self.initial_hidden(observation["guide"].shape[0])
        action, _, _ = self.joint_actor(observation, hid.b1, hid.b2)
        return action

    def predict(  # type: ignore[override]
        self,
        observation: dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Joint action for a batch of observations with recurrent memory (RecurrentPPO convention).

        The policy is deterministic (exploration noise is a training-time addition), so
        ``deterministic`` has no effect.

        :param observation: dict with ``guide``, ``scout``, ``noise`` (batched or a single observation).
        :param state: ``(b1, b2)`` arrays ``(n, gru_size)`` from the previous call, or None at the start.
        :param episode_start: ``(n,)`` flags; memories are reset to zero where True.
        :param deterministic: ignored.
        :return: actions ``(n, 4)`` (or ``(4,)`` for a single observation) and the new state ``(b1, b2)``.
        """
        single = np.asarray(observation["guide"]).ndim == 1
        obs = self._obs_tensors(observation)
        n = obs["guide"].shape[0]
        if state is None:
            b1 = torch.zeros((n, self.gru_size), device=self.device)
            b2 = torch.zeros_like(b1)
        else:
            b1 = torch.as_tensor(np.asarray(state[0], dtype=np.float32), device=self.device).reshape(n, -1)
            b2 = torch.as_tensor(np.asarray(state[1], dtype=np.float32), device=self.device).reshape(n, -1)
        if episode_start is not None:
            keep = torch.as_tensor(
                1.0 - np.asarray(episode_start, dtype=np.float32).reshape(n, 1), device=self.device
            )
            b1, b2 = b1 * keep, b2 * keep
        with torch.no_grad():
            action, b1, b2 = self.joint_actor(obs, b1, b2)
        actions = action.cpu().numpy()
        return (actions[0] if single else actions), (b1.cpu().numpy(), b2.cpu().numpy())

    def set_training_mode(self, mode: bool) -> None:
        for module in (self.guide_net, self.scout_net, *self.critics()):
            module.train(mode)
        self.training = mode


def noise_sigma(episode: int, nu: float, scale: float = 1.0) -> float:
    """Standard deviation of the exploration noise of Eq. (14): ``w ~ N(0, e^(−episode/ν))``.

    :param episode: number of finished training episodes. :param nu: decay ν (episodes).
    :param scale: multiplies the standard deviation (1 in the paper).
    """
    return scale * math.exp(-0.5 * episode / nu)


MultiInputPolicy = RMADDPGPolicy
