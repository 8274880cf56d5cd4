"""The differentiable channel as ``torch.nn.Module``s (the torch face of :mod:`effcomm.channel`)."""

from __future__ import annotations

import torch
from torch import nn

from effcomm.channel import AWGNChannel, Channel, RayleighChannel, Realisation, project_unit_disk


def project_disk(m: torch.Tensor) -> torch.Tensor:
    """P: projection onto the unit disk (what the environment does to every message;
    :func:`effcomm.channel.project_unit_disk` with ``xp=torch``).

    :param m: ``(..., 2)`` symbols as (Re, Im).
    """
    return project_unit_disk(m, torch)


class ChannelLayer(nn.Module):
    """Differentiable ``m̂ = P(m) + z`` with the environment's noise realisation ``z`` (Eq. 13).

    The environment owns the channel: it exposes this step's noise already scaled by its σ_z/√2
    (``obs["noise"]`` of :class:`~effcomm.envs.GuideScoutEnv`), so the layer holds no SNR and a policy
    built on it is right at whatever SNR the environment runs. Complex symbols are real tensors whose
    last axis is (Re, Im); the gradient flows from m̂ back into the transmitter.

    On a fading channel the environment also exposes the step's gain (``obs["h"]``); given ``h`` the
    layer computes ``m̂ = h·P(m) + z``, the same :meth:`effcomm.channel.Channel.apply` the game applies.

    :param gradient: let the gradient through (Eq. 13). False stops it at the channel: m̂ is computed
        from a detached m, so nothing downstream of the channel (the scout, a loss on the scout's moves)
        trains the transmitter — the RIAL side of the DIAL-versus-RIAL question.
    """

    _AWGN: Channel = AWGNChannel()
    _FADING: Channel = RayleighChannel()

    def __init__(self, gradient: bool = True) -> None:
        super().__init__()
        self.gradient = bool(gradient)

    def forward(self, m: torch.Tensor, z: torch.Tensor, h: torch.Tensor | None = None) -> torch.Tensor:
        """:param m: ``(..., 2)`` transmitted symbols. :param z: ``(..., 2)`` the environment's noise.
        :param h: ``(..., 2)`` the environment's fading gain (None on AWGN)."""
        x = m if self.gradient else m.detach()
        channel = self._AWGN if h is None else self._FADING
        return channel.apply(x, Realisation(z=z, h=h), xp=torch)

    def extra_repr(self) -> str:
        return "" if self.gradient else "gradient=False"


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
