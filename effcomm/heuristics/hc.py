"""The paper's heuristic schemes HC (MMSE) and HC (2 Phase) (Sec. IV-A, Algorithm 1), vectorized.

Phase 1 (both schemes). The guide sends the displacement ``u⁽ᵗ⁾ = g − p⁽ᵗ⁻¹⁾`` as one complex symbol
``v = u_x + j u_y`` scaled by the gain ``d⁽ᵗ⁾ = 1/σ⁽ᵗ⁾``; the scout inverts the scaling, forms the MVU
estimate ``ĝ⁽ᵗ⁾ = p⁽ᵗ⁻¹⁾ + (Re, Im)(m̂/d)`` (per-axis noise variance ``σ_z²/(2d²)``), folds it into its
belief and moves ``p ← p + clip(b₂ − p, −k, k)``. The belief is the exact posterior on the integer grid
under a uniform prior and the Gaussian likelihoods of all estimates: the likelihood product is a
Gaussian with the precision-weighted mean ``μ`` of the estimates and variance ``1/Λ``, and
``b₂ = E[g | ĝ⁽¹⁾…ĝ⁽ᵗ⁾]``, ``b₁ = Var[g | …]`` per axis are its moments on the grid
(:func:`effcomm.posterior.grid_gaussian_moments`).

Phase 2 (HC (2 Phase) only) starts on the step after ξ first becomes 1 and lasts to the end. The gain
follows ``d⁽ᵗ⁾ = 2·exp((d⁽ᵗ⁻¹⁾)²/(16σ_z²))`` on the previous *nominal* gain, and the scout moves to the
grid point nearest ``μ`` (the maximum-likelihood estimate), clipped to ``k`` per axis.

Choices where the paper leaves room (defaults first; see docs/heuristics.md):

1. ``gain="rms"``: ``σ = sqrt(‖b₂ − p‖² + tr b₁)``, the RMS distance under the scout's belief, which
   meets the average power constraint exactly. ``gain="mean-norm"``: the paper's literal
   ``σ = E‖u‖₂`` under a Gaussian belief N(b₂ − p, diag b₁), by 8×8 Gauss–Hermite quadrature.
2. ``power="genie"``: when ``|d·v| > 1`` the guide lowers ``d`` to ``1/|v|`` and the scout knows the
   ``d`` actually used (the paper's assumption). ``power="clip"``: the message is projected onto the
   unit disk and the scout divides by the nominal ``d`` (no genie; the estimate is then biased).
3. The scout knows the gain ``d`` every step (the paper: "we assume the scout knows the scaling factor
   d"). In this implementation the guide and scout parts share that one number; nothing else crosses
   between them: the guide reads o₁ = (p, g) and the scout reads o₂ = (m̂, p, ξ).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from effcomm.channel import project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation, context_bit
from effcomm.posterior import grid_gaussian_moments

GainRule = Literal["rms", "mean-norm"]
PowerRule = Literal["genie", "clip"]

#: Exponent cap for the phase-2 gain recursion (the gain is capped by the power constraint anyway).
_MAX_GAIN_EXPONENT = 300.0

_GH_NODES, _GH_WEIGHTS = np.polynomial.hermite_e.hermegauss(8)
_GH_WEIGHTS = _GH_WEIGHTS / _GH_WEIGHTS.sum()


@dataclass(frozen=True)
class HCOptions:
    """Options of the HC schemes (see the module docstring).

    :param two_phase: use phase 2 (HC (2 Phase)); False gives HC (MMSE), which never uses ξ.
    :param gain: phase-1 gain rule, ``"rms"`` or ``"mean-norm"``.
    :param power: per-use power rule, ``"genie"`` or ``"clip"``.
    """

    two_phase: bool = True
    gain: GainRule = "rms"
    power: PowerRule = "genie"

    def __post_init__(self) -> None:
        if self.gain not in ("rms", "mean-norm"):
            raise ValueError(f"gain must be 'rms' or 'mean-norm', got {self.gain!r}")
        if self.power not in ("genie", "clip"):
            raise ValueError(f"power must be 'genie' or 'clip', got {self.power!r}")


def expected_norm(mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """E‖x‖₂ for x ~ N(mean, diag(var)) in 2-D, by 8×8 Gauss–Hermite quadrature.

    :param mean: ``(n, 2)`` means.
    :param var: ``(n, 2)`` per-axis variances.
    """
    sd = np.sqrt(var)
    x = mean[:, 0, None] + sd[:, 0, None] * _GH_NODES[None, :]
    y = mean[:, 1, None] + sd[:, 1, None] * _GH_NODES[None, :]
    r = np.sqrt(x[:, :, None] ** 2 + y[:, None, :] ** 2)
    return np.einsum("nij,i,j->n", r, _GH_WEIGHTS, _GH_WEIGHTS)


class HeuristicTwoPhase:
    """HC (2 Phase), Algorithm 1, over a batch of episodes (the :class:`BatchedPolicy` interface).

    Memory per episode: the scout's belief ``b₂`` (posterior mean) and ``b₁`` (posterior variance per
    axis), the sufficient statistics of the likelihood (precision ``Λ`` and precision-weighted sum of
    estimates), the gain, and the phase.

    :param options: scheme options; ``HCOptions(two_phase=False)`` is HC (MMSE).
    """

    name = "hc-2phase"

    def __init__(self, options: HCOptions | None = None) -> None:
        self.options = options or HCOptions()
        if not self.options.two_phase:
            self.name = "hc-mmse"

    # -- BatchedPolicy ----------------------------------------------------------------------------
    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Start ``n`` episodes: uniform prior on the grid, ``b₂ = (H/2, W/2)``, ``b₁ = ((G+1)²−1)/12``."""
        self.config = config
        self.noise_var = config.noise_var
        self.size = np.array([config.height, config.width], dtype=np.float64)
        self.t = 0
        prior_var = ((self.size + 1.0) ** 2 - 1.0) / 12.0
        self.b2 = np.tile(self.size / 2.0, (n, 1))
        self.b1 = np.tile(prior_var, (n, 1))
        self.lam = np.zeros(n)
        self.wsum = np.zeros((n, 2))
        self.d_nominal = np.zeros(n)
        self.d_used = np.zeros(n)
        self.guide_phase2 = np.zeros(n, dtype=bool)
        self.scout_phase2 = np.zeros(n, dtype=bool)

    def keep(self, mask: np.ndarray) -> None:
        for name in ("b2", "b1", "lam", "wsum", "d_nominal", "d_used", "guide_phase2", "scout_phase2"):
            setattr(self, name, getattr(self, name)[mask])

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """The guide's message ``m = d·(u_x + j u_y)`` with ``u = g − p`` (Algorithm 1)."""
        p, g = obs.p, obs.g
        u = g - p
        phase2 = self.guide_phase2
        if self.options.two_phase and self.t > 0:
            phase2 |= context_bit(g, p, self.config.k)
        d_nom = self._phase1_gain(p)
        if phase2.any():
            exponent = np.minimum(self.d_nominal[phase2] ** 2 / (16.0 * self.noise_var), _MAX_GAIN_EXPONENT)
            d_nom[phase2] = 2.0 * np.exp(exponent)
        self.d_nominal = d_nom
        v = u[:, 0] + 1j * u[:, 1]
        if self.options.power == "genie":
            norm_v = np.abs(v)
            d = np.where(d_nom * norm_v > 1.0, 1.0 / np.maximum(norm_v, 1e-300), d_nom)
            m = d * v
        else:
            d = d_nom
            m = d * v
            m = project_unit_disk(m)
        self.d_used = d  # the gain the scout divides by (known to the scout, as in the paper)
        return m

    def scout(self, obs: ScoutObservation) -> np.ndarray:
        """The scout's belief update and move (Algorithm 1); reads only o₂ = (m̂, p, ξ) and d."""
        p = obs.p
        k = self.config.k
        phase2 = self.scout_phase2
        if self.options.two_phase and self.t > 0:
            phase2 |= obs.xi
        d = self.d_used
        # MVU estimate from this message and its precision per axis, 2d²/σ_z².
        ghat = p + np.stack([obs.mhat.real, obs.mhat.imag], axis=1) / d[:, None]
        precision = 2.0 * d * d / self.noise_var
        self.lam += precision
        self.wsum += precision[:, None] * ghat
        mu = self.wsum / self.lam[:, None]
        a = np.empty_like(p)
        if phase2.any():
            ph1 = np.flatnonzero(~phase2)
            ph2 = np.flatnonzero(phase2)
            target = np.clip(np.rint(mu[ph2]), 0.0, self.size)
            a[ph2] = np.clip(target - p[ph2], -k, k)
            if ph1.size:
                a[ph1] = self._phase1_move(mu, p, ph1)
        else:
            a[:] = self._phase1_move(mu, p, None)
        self.t += 1
        return a

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The scout's memory for the running episodes (for rollouts): belief mean ``b2``, belief
        variance ``b1``, likelihood mean ``mu`` and variance ``var``, phase, and the gain used."""
        lam = np.maximum(self.lam, 1e-300)
        return {
            "b2": self.b2.copy(),
            "b1": self.b1.copy(),
            "mu": self.wsum / lam[:, None],
            "var": 1.0 / lam,
            "phase": 1 + self.scout_phase2.astype(np.int64),
            "gain": self.d_used.copy(),
        }

    # -- internals ----------------------------------------------------------------------------------
    def _phase1_gain(self, p: np.ndarray) -> np.ndarray:
        offset = self.b2 - p
        if self.options.gain == "rms":
            sigma = np.sqrt(np.sum(offset * offset, axis=1) + self.b1[:, 0] + self.b1[:, 1])
        else:
            sigma = expected_norm(offset, self.b1)
        return 1.0 / np.maximum(sigma, 1e-150)

    def _phase1_move(self, mu: np.ndarray, p: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """Update b₂, b₁ (posterior moments on the grid) for ``rows`` and return clip(b₂ − p, ±k)."""
        var = 1.0 / self.lam if rows is None else 1.0 / self.lam[rows]
        m = mu if rows is None else mu[rows]
        b2 = np.empty_like(m)
        b1 = np.empty_like(m)
        for axis in (0, 1):
            b2[:, axis], b1[:, axis] = grid_gaussian_moments(m[:, axis], var, int(self.size[axis]))
        if rows is None:
            self.b2, self.b1 = b2, b1
            return np.clip(b2 - p, -self.config.k, self.config.k)
        self.b2[rows], self.b1[rows] = b2, b1
        return np.clip(b2 - p[rows], -self.config.k, self.config.k)


class HeuristicMMSE(HeuristicTwoPhase):
    """HC (MMSE): phase 1 of Algorithm 1 only; never uses ξ.

    :param options: scheme options (``two_phase`` is forced to False).
    """

    name = "hc-mmse"

    def __init__(self, options: HCOptions | None = None) -> None:
        opts = options or HCOptions()
        super().__init__(HCOptions(two_phase=False, gain=opts.gain, power=opts.power))
