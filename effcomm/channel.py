"""Complex AWGN channel with a per-use power constraint (paper Sec. III).

The guide transmits one complex symbol ``m`` per step; the scout receives

    m̂ = P(m) + z,    z ~ CN(0, σ_z²)   (Re z and Im z each ~ N(0, σ_z²/2)),

where ``P`` projects onto the unit disk, enforcing the per-channel-use constraint |m|² ≤ 1, and
``SNR = 10·log10(1/σ_z²)`` dB.

There is one definition, :class:`AWGNChannel`, with a numpy face (:meth:`AWGNChannel.apply`, the
reference the tests check the environments against; the batched game :mod:`effcomm.envs.game`, which
the evaluator plays, applies the same :func:`project_unit_disk` and adds the noise of its episode
streams itself, scaled by :attr:`AWGNChannel.noise_std_per_axis`), and a differentiable torch face
(:meth:`AWGNChannel.apply_torch`, wrapped as the module :class:`effcomm.torch_channel.AWGNChannelLayer`)
whose noise is reparameterised (``z = (σ_z/√2)·ε`` with ε a standard normal supplied by the caller or
drawn), so gradients flow from m̂ back into the transmitter. Complex symbols are plain complex numpy
arrays; in torch they are real tensors whose last axis is (Re, Im).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # torch is only needed for the differentiable face
    import torch

SNR_DB_MIN = -60.0
SNR_DB_MAX = 60.0
_INSIDE = 1.0 - 4.0 * np.finfo(np.float64).eps


def validate_snr_db(snr_db: float) -> float:
    """Return ``snr_db`` as a float, or raise ``ValueError`` with a one-line message.

    :param snr_db: signal-to-noise ratio in dB; must be finite and within [-60, 60].
    """
    try:
        value = float(snr_db)
    except (TypeError, ValueError):
        raise ValueError(f"SNR must be a number of dB, got {snr_db!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"SNR must be finite, got {snr_db!r}")
    if not SNR_DB_MIN <= value <= SNR_DB_MAX:
        raise ValueError(f"SNR must be within [{SNR_DB_MIN:g}, {SNR_DB_MAX:g}] dB, got {value:g}")
    return value


def noise_variance(snr_db: float) -> float:
    """σ_z² = 10^(-SNR/10) for a unit power budget (paper Sec. III).

    :param snr_db: signal-to-noise ratio in dB.
    """
    return 10.0 ** (-validate_snr_db(snr_db) / 10.0)


def project_unit_disk(m: np.ndarray) -> np.ndarray:
    """Project complex symbols onto the unit disk, so that |m|² ≤ 1 holds exactly.

    Symbols already inside are returned unchanged; symbols outside are scaled to modulus one.

    :param m: complex array of transmitted symbols.
    """
    m = np.asarray(m, dtype=np.complex128)
    power = m.real * m.real + m.imag * m.imag
    # Scale by a hair less than 1/|m| so that rounding can never leave |m|² above 1.
    scale = np.where(power > 1.0, _INSIDE / np.sqrt(np.maximum(power, 1.0)), 1.0)
    return m * scale


@dataclass(frozen=True)
class AWGNChannel:
    """Complex AWGN channel ``m̂ = P(m) + z`` with ``z ~ CN(0, σ_z²)`` (paper Sec. III).

    :param snr_db: SNR = 10·log10(1/σ_z²) in dB, within [-60, 60].
    """

    snr_db: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "snr_db", validate_snr_db(self.snr_db))

    @property
    def noise_var(self) -> float:
        """σ_z², the total (complex) noise variance."""
        return 10.0 ** (-self.snr_db / 10.0)

    @property
    def noise_std_per_axis(self) -> float:
        """σ_z/√2, the standard deviation of Re z and of Im z."""
        return math.sqrt(self.noise_var / 2.0)

    def noise_from_normals(self, eps: np.ndarray) -> np.ndarray:
        """Complex noise ``z = (σ_z/√2)(ε_re + j ε_im)`` from standard normals whose last axis is 2.

        :param eps: real array of standard normal samples, last axis (Re, Im).
        """
        eps = np.asarray(eps, dtype=np.float64)
        return self.noise_std_per_axis * (eps[..., 0] + 1j * eps[..., 1])

    def sample_noise(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Draw complex noise samples ``z ~ CN(0, σ_z²)``.

        :param rng: numpy random generator.
        :param shape: shape of the returned complex array.
        """
        return self.noise_from_normals(rng.standard_normal((*shape, 2)))

    def apply(self, m: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """numpy face: ``m̂ = P(m) + z`` for a given complex noise realisation ``z``.

        :param m: complex transmitted symbols (any modulus; projected onto the unit disk).
        :param noise: complex noise samples ``z`` of the same shape (e.g. from :meth:`sample_noise`).
        """
        return project_unit_disk(m) + noise

    def apply_torch(self, m: torch.Tensor, eps: torch.Tensor | None = None) -> torch.Tensor:
        """torch face: differentiable ``m̂ = P(m) + (σ_z/√2)·ε`` (reparameterised noise).

        :param m: real tensor ``(..., 2)`` holding (Re m, Im m).
        :param eps: standard normal tensor of the same shape; drawn with ``torch.randn_like`` if None.
        """
        import torch

        mag = torch.linalg.vector_norm(m, dim=-1, keepdim=True)
        projected = m / torch.clamp(mag, min=1.0)
        if eps is None:
            eps = torch.randn_like(m)
        return projected + self.noise_std_per_axis * eps

