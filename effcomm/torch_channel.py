"""The differentiable AWGN channel as a ``torch.nn.Module`` (the torch face of :class:`AWGNChannel`)."""

from __future__ import annotations

import torch
from torch import nn

from effcomm.channel import AWGNChannel


class AWGNChannelLayer(nn.Module):
    """Differentiable complex AWGN channel ``m̂ = P(m) + (σ_z/√2)·ε`` (paper Sec. III, Eq. 13).

    Complex symbols are real tensors whose last axis is (Re, Im). ``P`` projects onto the unit disk.
    The noise is reparameterised: pass the environment's standard-normal sample ``eps`` so that the
    policy uses exactly the noise realisation the environment applies, or leave it ``None`` to draw
    fresh noise (e.g. the emulated channel in the critic target of Eq. 12).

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
