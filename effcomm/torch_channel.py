"""The differentiable channel as ``torch.nn.Module``s (the torch face of :mod:`effcomm.channel`).

:class:`ChannelLayer` is the learners' channel (Eq. 13): built from the environment's channel (a
:class:`~effcomm.channel.Channel`, or its :func:`channel_spec` as stored with a policy), it applies
exactly :meth:`Channel.apply(m, realisation, xp=torch) <effcomm.channel.Channel.apply>` with the
realisation the environment exposes in its observation (``noise``; ``h`` on a fading channel; ``flips`` /
``erasures`` on a binary channel), so that the gradient reaches the transmitter through the map the game
applies. On the binary channels the forward value is always the game's m̂ (the same bits); what can be
chosen is the gradient (``relaxation``):

* ``"ste"`` (straight-through): the sign's gradient is the identity's (:meth:`_Binary.signs`), so
  ``∂m̂/∂m = 1 − 2f`` on the BSC and ``1 − e`` on the BEC (an erased use passes no gradient).
* ``"gumbel"``: the gradient of a relaxed channel with temperature τ (Sionna's relaxed
  ``BinarySymmetricChannel``/``BinaryErasureChannel`` style, a binary Gumbel-softmax): the sign relaxed
  to ``tanh(m/τ)`` and the flip (erasure) to ``ẽ = σ((logit(pb) + L)/τ)`` with logistic noise L drawn
  *given the environment's mask* (``L = logit(U)``, U uniform on the part of (0, 1) where the mask is what
  the environment drew), so that ẽ → f as τ → 0 and the relaxation never contradicts the realisation;
  ``m̂ = hard + (soft − soft.detach())`` keeps the hard value forward. The BEC uses the relaxed erasure
  ``x̃·(1 − ẽ)``. The noise L comes from torch's global generator (seeded with the run).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from effcomm.channel import (
    AWGNChannel,
    Channel,
    RayleighChannel,
    Realisation,
    channel_class,
    make_channel,
    project_unit_disk,
)

#: The gradient a binary channel's layer passes back (:class:`ChannelLayer` ``relaxation``).
RELAXATIONS: tuple[str, ...] = ("ste", "gumbel")


def project_disk(m: torch.Tensor) -> torch.Tensor:
    """P: projection onto the unit disk (what the environment does to every message;
    :func:`effcomm.channel.project_unit_disk` with ``xp=torch``).

    :param m: ``(..., 2)`` symbols as (Re, Im).
    """
    return project_unit_disk(m, torch)


def channel_spec(channel: Channel) -> dict[str, Any]:
    """What a learned policy stores of its channel: the parameters that fix its networks' inputs and its
    channel layer: ``name`` and the channel's :attr:`~effcomm.channel.Channel.parameters` (``fading`` and
    ``csi`` for Rayleigh; ``bits`` and ``pb`` for a binary channel; none for AWGN), as plain values.
    The SNR is not part of it: the environment scales the noise it exposes.

    :param channel: the environment's channel.
    """
    return {"name": channel.name, **{key: _plain(getattr(channel, key)) for key in channel.parameters}}


def _plain(value: Any) -> Any:
    """A parameter as a plain Python value (a numpy scalar's ``item()``), as a checkpoint stores it."""
    item = getattr(value, "item", None)
    return item() if callable(item) else value


def channel_from_spec(spec: dict[str, Any] | None) -> Channel:
    """The channel a :func:`channel_spec` describes (None: AWGN, what a policy stored before channels were
    named). :raises ValueError: one line, for an unknown name or a bad parameter."""
    from effcomm.envs.config import GuideScoutConfig

    if spec is None:
        return AWGNChannel()
    if not isinstance(spec, dict) or "name" not in spec:
        raise ValueError(f"a policy's channel must be a mapping with a name, got {spec!r}")
    name, rest = spec["name"], {k: v for k, v in spec.items() if k != "name"}
    extra = sorted(set(rest) - set(channel_class(name).parameters))
    if extra:
        raise ValueError(f"the {name} channel has no parameter(s) {', '.join(extra)}")
    # The config validates the parameters and make_channel builds the channel, at 0 dB: the SNR is the env's.
    return make_channel(GuideScoutConfig(channel=name, snr_db=0.0, **rest))


def same_channel(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Where two :func:`channel_spec` differ in what a trained policy is specific to: the name, the
    fading, the CSI and the bits (``pb``, like the SNR, is an operating point a policy may be played at).

    :return: ``["key a vs b", …]``, empty when they agree."""
    diffs = [
        f"{key} {a.get(key)!r} vs {b.get(key)!r}"
        for key in ("name", "fading", "csi", "bits")
        if a.get(key) != b.get(key)
    ]
    return diffs


def relaxed_mask(mask: torch.Tensor, pb: float, temperature: float) -> torch.Tensor:
    """A relaxed flip (erasure) ``ẽ = σ((logit(pb) + L)/τ)`` consistent with the environment's mask: the
    logistic noise L is drawn given that ``logit(pb) + L > 0`` exactly where ``mask`` is 1.

    :param mask: ``(..., bits)`` 0/1. :param pb: the channel's probability. :param temperature: τ > 0.
    """
    p = min(max(float(pb), 1e-6), 1.0 - 1e-6)
    u = torch.rand(mask.shape, dtype=torch.float32, device=mask.device)
    flipped = mask.to(torch.float32)
    # U uniform on (1 − p, 1) where flipped, on (0, 1 − p) elsewhere: logit(U) > logit(1 − p) ⟺ flipped.
    u = flipped * (1.0 - p + p * u) + (1.0 - flipped) * ((1.0 - p) * u)
    u = torch.clamp(u, 1e-7, 1.0 - 1e-7)
    logistic = torch.log(u) - torch.log1p(-u)
    return torch.sigmoid((math.log(p / (1.0 - p)) + logistic) / float(temperature))


class ChannelLayer(nn.Module):
    """Differentiable m̂ with the environment's realisation (Eq. 13): ``Channel.apply(m, realisation,
    xp=torch)`` of the environment's channel.

    The environment owns the channel: it exposes this step's noise already scaled by its σ_z/√2
    (``obs["noise"]`` of :class:`~effcomm.envs.GuideScoutEnv`), so the layer holds no SNR and a policy
    built on it is right at whatever SNR the environment runs. Complex symbols are real tensors whose
    last axis is (Re, Im); the gradient flows from m̂ back into the transmitter. On a fading channel the
    environment also exposes the step's gain (``obs["h"]``): ``m̂ = h·P(m) + z``. On a binary channel the
    realisation is the mask (``obs["flips"]`` / ``obs["erasures"]``) and the message ``(..., bits)`` reals.

    :param gradient: let the gradient through (Eq. 13). False stops it at the channel: m̂ is computed
        from a detached m, so nothing downstream of the channel (the scout, a loss on the scout's moves)
        trains the transmitter — the RIAL side of the DIAL-versus-RIAL question.
    :param channel: the environment's channel (default: AWGN, or Rayleigh where an ``h`` is given, as
        before channels were named).
    :param relaxation: the binary channels' gradient, :data:`RELAXATIONS` (module docstring).
    :param temperature: τ of the ``gumbel`` relaxation.
    """

    _AWGN: Channel = AWGNChannel()
    _FADING: Channel = RayleighChannel()

    def __init__(
        self,
        gradient: bool = True,
        channel: Channel | None = None,
        relaxation: str = "ste",
        temperature: float = 0.5,
    ) -> None:
        super().__init__()
        self.gradient = bool(gradient)
        if relaxation not in RELAXATIONS:
            raise ValueError(f"binary_relaxation must be one of {', '.join(RELAXATIONS)}, got {relaxation!r}")
        t = temperature
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t <= 0:
            raise ValueError(f"gumbel_temperature must be a number > 0, got {temperature!r}")
        self.channel_model = channel
        self.relaxation = relaxation
        self.temperature = float(temperature)

    def forward(self, m: torch.Tensor, z: torch.Tensor, h: torch.Tensor | None = None) -> torch.Tensor:
        """:param m: ``(..., 2)`` transmitted symbols (``(..., bits)`` reals on a binary channel).
        :param z: ``(..., 2)`` the environment's noise (the ``(..., bits)`` mask on a binary channel).
        :param h: ``(..., 2)`` the environment's fading gain (None without fading)."""
        x = m if self.gradient else m.detach()
        channel = self.channel_model
        if channel is None:
            channel = self._AWGN if h is None else self._FADING
        if not channel.bits:
            return channel.apply(x, Realisation(z=z, h=h), xp=torch)
        real = Realisation(z=None, mask=z)
        if self.relaxation == "ste" or not (torch.is_grad_enabled() and x.requires_grad):
            return channel.apply(x, real, xp=torch)
        hard = channel.apply(x.detach(), real, xp=torch)
        soft_x = torch.tanh(x / self.temperature)
        e = relaxed_mask(z, channel.pb, self.temperature)  # type: ignore[attr-defined]
        soft = channel.soft_apply(soft_x, e)  # the BSC's x̃·(1 − 2ẽ), the BEC's x̃·(1 − ẽ), …
        return hard + (soft - soft.detach())

    def extra_repr(self) -> str:
        parts = [] if self.gradient else ["gradient=False"]
        if self.channel_model is not None and self.channel_model.name != "awgn":
            parts.append(f"channel={self.channel_model.describe()}")
            if self.channel_model.bits:
                parts.append(f"relaxation={self.relaxation}")
        return ", ".join(parts)


class AWGNChannelLayer(nn.Module):
    """Differentiable complex AWGN channel ``m̂ = P(m) + (σ_z/√2)·ε`` at a fixed SNR (paper Sec. III).

    For emulating the channel where no environment supplies the noise (e.g. an unrolled game in a
    warm start); pass standard normals ``eps`` or leave ``None`` to draw fresh noise.

    :param snr_db: SNR in dB, within [-60, 60].
    """

    def __init__(self, snr_db: float = 0.0) -> None:
        super().__init__()
        self.channel = AWGNChannel(snr_db)

    def forward(self, m: torch.Tensor, eps: torch.Tensor | None = None) -> torch.Tensor:
        """:param m: ``(..., 2)`` transmitted symbols. :param eps: ``(..., 2)`` standard normals or None."""
        return self.channel.apply_torch(m, eps)

    def extra_repr(self) -> str:
        return f"snr_db={self.channel.snr_db:g}"
