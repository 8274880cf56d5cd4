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

Choices where the paper leaves room (defaults first; see docs/heuristics.md). Item 0 is the belief above,
common to both ``info`` rules:

1. ``gain="rms"``: ``σ = sqrt(‖b₂ − p‖² + tr b₁)``, the RMS distance under the scout's belief, which
   meets the average power constraint exactly. ``gain="mean-norm"``: the paper's literal
   ``σ = E‖u‖₂`` under a Gaussian belief N(b₂ − p, diag b₁), by 8×8 Gauss–Hermite quadrature.
2. ``power="genie"``: when ``|d·v| > 1`` the guide lowers ``d`` to ``1/|v|`` and the scout knows the
   ``d`` actually used (the paper's assumption). ``power="clip"``: the message is projected onto the
   unit disk and the scout divides by the nominal ``d`` (no genie; the estimate is then biased).
3. The scout knows the gain ``d`` every step (the paper: "we assume the scout knows the scaling factor
   d"). In this implementation the guide and scout parts share that one number, and the guide's gain
   (item 1) reads the scout's belief ``b₂, b₁``: this is ``info="shared"``, the default.

``info="decentralized"`` (:mod:`effcomm.heuristics.halves`) drops both shared items: the guide half
reads only o₁ = (g, p) and the scout half only o₂ = (m̂, p, ξ), each with its own copy of the public
rules below, and nothing crosses between them but the channel (and the scout's moves, which the guide
sees as p). Its choices (constants in :class:`~effcomm.heuristics.halves.PublicRules`, chosen on seed 1):

4. *Public record.* Both halves keep, per episode, what both observe: the positions p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾
   (the guide computes it from g and p, the scout observes it), and the public precision
   ``Λ_t = Σ_s 2d_s²/σ_z²``, the precision of the scout's Gaussian statistic in the linear-Gaussian
   model (Eq. (4)'s MVU estimates), which depends on the gains only, not on any received symbol. The
   public variance per axis is ``v_t = 1/(1/v₀ + Λ_t)`` with ``v₀`` the uniform prior's variance.
5. *Reading the scout's moves.* The scout moves ``clip(b₂ − p, −k, k)`` (Algorithm 1), so a move
   shorter than k on an axis lands on its estimate ("settled"): g then lies in
   ``[p − c√v, p + c√v]`` with high probability (c = ``spread`` = 3). A move of exactly k says only
   "beyond": the interval's near end moves up to ``p − c√v`` and its far end stays. ξ⁽ᵗ⁻¹⁾ = 1 says
   ``‖g − p‖∞ ≤ k/2`` exactly and intersects the interval with that box; ξ = 0 is not used.
6. *Public gain (replaces items 1–2).* ``d = min(1/sqrt(κ·(M_x + M_y)), d_max)`` with ``M`` the public
   second moment of ``g − p`` per axis: ``v`` on a settled axis (at most the interval's), else that of
   g uniform on the interval. κ = ``clip(2 + 0.25·SNR_dB, 1, 3)`` (``power_margin``, ``margin_per_db``,
   ``max_margin``; κ = 1 would meet the average power exactly under the public belief, as
   ``gain="rms"`` does under the scout's; a larger κ projects fewer messages, which matters more at high
   SNR, where the steps to converge are there); ``d_max`` = ``max_gain`` = 1, so that an error of one
   cell along an axis is sent unprojected. The message is projected onto the unit disk (no genie), and
   Λ counts the nominal ``2d²/σ_z²``.
7. *Phase 2 (HC (2 Phase)).* It starts on the step after ξ first becomes 1, as in the shared scheme
   (ξ is public). Algorithm 1's recursion ``d⁽ᵗ⁾ = 2·exp((d⁽ᵗ⁻¹⁾)²/(16σ_z²))`` runs on the previous
   *nominal* gain, which is public here (items 4–6), and the gain used is the smaller of it and item
   6's; the scout moves to the grid point nearest μ, as in item 0's phase 2. Nothing else crosses.
8. *Decoding, knowing that messages may be projected.* The scout forms ``ĝ = p + m̂/d`` with the
   public d and the nominal precision (Eq. (4)); when ``|m̂| ≥ 1`` (``censor_at``) the symbol may be a
   projected one, whose ``m̂/d`` understates ``|g − p|``, and the scout scales that estimate by 1.3
   (``censor_boost``). Its belief and moves are then those of the shared scheme.
9. *Stall rule.* A projected message leaves the scout's estimate biased while Λ keeps growing, so
   the gain outruns the error and later messages are projected too. A scout that settled on its
   estimate on both axes while the public variance is at most ``stall_var`` = 0.2 should have arrived;
   the episode going on says it has not. Both halves then set Λ back to that of variance
   ``reset_var`` = 2 per axis (the scout keeps its mean, widening its belief) and widen the interval
   around the scout, so that the gain drops and new messages outweigh the biased ones.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from effcomm.channel import equalise, make_channel, project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation, linf
from effcomm.posterior import grid_gaussian_moments

GainRule = Literal["rms", "mean-norm"]
PowerRule = Literal["genie", "clip"]
InfoRule = Literal["shared", "decentralized"]

#: The most pilot steps of ``HCOptions.pilot``.
MAX_PILOT = 20

#: Exponent cap for the phase-2 gain recursion (the gain is capped by the power constraint anyway).
_MAX_GAIN_EXPONENT = 300.0

#: A hair below 1, so that |d·v| = 1 after rounding never exceeds the unit disk.
_UNIT = 1.0 - 4.0 * np.finfo(np.float64).eps

_GH_NODES, _GH_WEIGHTS = np.polynomial.hermite_e.hermegauss(8)
_GH_WEIGHTS = _GH_WEIGHTS / _GH_WEIGHTS.sum()


@dataclass(frozen=True)
class HCOptions:
    """Options of the HC schemes (see the module docstring).

    :param two_phase: use phase 2 (HC (2 Phase)); False gives HC (MMSE), which never uses ξ.
    :param gain: phase-1 gain rule, ``"rms"`` or ``"mean-norm"``.
    :param power: per-use power rule, ``"genie"`` or ``"clip"`` (``info="shared"`` only).
    :param info: ``"shared"`` (the paper's assumptions, items 1–3) or ``"decentralized"`` (each half
        reads only its own observations, items 4–9; :mod:`effcomm.heuristics.halves`).
    :param pilot: pilot steps, 0 … 20 (``info="decentralized"`` on block fading without CSI only): the
        first ``pilot`` steps send the known symbol 1, from which the scout estimates the episode's gain
        (:mod:`effcomm.heuristics.halves`); 0, the default, sends none.
    """

    two_phase: bool = True
    gain: GainRule = "rms"
    power: PowerRule = "genie"
    info: InfoRule = "shared"
    pilot: int = 0

    def __post_init__(self) -> None:
        if self.gain not in ("rms", "mean-norm"):
            raise ValueError(f"gain must be 'rms' or 'mean-norm', got {self.gain!r}")
        if self.power not in ("genie", "clip"):
            raise ValueError(f"power must be 'genie' or 'clip', got {self.power!r}")
        if self.info not in ("shared", "decentralized"):
            raise ValueError(f"info must be 'shared' or 'decentralized', got {self.info!r}")
        if self.info == "decentralized" and self.gain != "rms":
            raise ValueError("info=decentralized has its own public gain rule: gain must be 'rms'")
        pilot = self.pilot
        if isinstance(pilot, str) and pilot.strip().isdigit():
            pilot = int(pilot)
        if isinstance(pilot, bool) or not isinstance(pilot, int) or not 0 <= pilot <= MAX_PILOT:
            raise ValueError(
                f"pilot must be a number of pilot steps within [0, {MAX_PILOT}], got {self.pilot!r}"
            )
        object.__setattr__(self, "pilot", pilot)
        if pilot and self.info != "decentralized":
            raise ValueError("pilot is an option of info=decentralized")


def uniform_prior(n: int, config: GuideScoutConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The scout's belief before any message: the uniform prior on the grid, ``b₂ = (H/2, W/2)`` and
    ``b₁ = ((G+1)²−1)/12`` per axis, as ``(b₂x, b₂y, b₁x, b₁y)`` for ``n`` episodes."""
    height, width = float(config.height), float(config.width)
    return (
        np.full(n, height / 2.0),
        np.full(n, width / 2.0),
        np.full(n, ((height + 1) ** 2 - 1) / 12.0),
        np.full(n, ((width + 1) ** 2 - 1) / 12.0),
    )


def move_targets(
    mux: np.ndarray,
    muy: np.ndarray,
    phase2: np.ndarray,
    two_phase: bool,
    config: GuideScoutConfig,
    belief: Callable[[np.ndarray | None], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray]:
    """Where Algorithm 1's scout moves to (before the clip to ``k``): the belief mean ``b₂`` in phase 1,
    the grid point nearest the MLE ``μ`` in phase 2 (HC (2 Phase) only).

    :param mux: ``μ`` per row, x axis. :param muy: y axis.
    :param phase2: the rows in phase 2.
    :param two_phase: whether the scheme has a phase 2.
    :param config: the game (the world's bounds).
    :param belief: updates the phase-1 belief of the given rows (None: all) and returns ``(b₂x, b₂y)``.
    """
    if not (two_phase and phase2.any()):
        return belief(None)
    tx = np.clip(np.rint(mux), 0.0, config.height)
    ty = np.clip(np.rint(muy), 0.0, config.width)
    rows = np.flatnonzero(~phase2)
    if rows.size:
        bx, by = belief(rows)
        tx[rows] = bx[rows]
        ty[rows] = by[rows]
    return tx, ty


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


class GridBelief(Protocol):
    """A holder of HC's per-axis grid moments ``b₂`` (mean) and ``b₁`` (variance)."""

    b2x: np.ndarray
    b2y: np.ndarray
    b1x: np.ndarray
    b1y: np.ndarray


def update_grid_belief(
    state: GridBelief,
    config: GuideScoutConfig,
    mux: np.ndarray,
    muy: np.ndarray,
    var: np.ndarray,
    rows: np.ndarray | None,
) -> None:
    """``b₂, b₁`` of ``state`` = the posterior moments on the grid of the Gaussian likelihood N(μ, var)
    per axis (item 0), for ``rows`` (None: all). Used by both ``info`` rules' scouts.

    :param state: the holder of ``b2x, b2y, b1x, b1y``. :param config: the game (its grid size).
    :param mux: μ along x (all rows). :param muy: along y. :param var: the likelihood's variance.
    :param rows: the rows to update.
    """
    height, width = config.height, config.width
    if rows is not None:
        mux, muy, var = mux[rows], muy[rows], var[rows]
    if height == width:  # one call for both axes (the posterior's per-call cost is not negligible)
        n = mux.shape[0]
        both_mu, both_var = np.concatenate([mux, muy]), np.concatenate([var, var])
        mean, variance = grid_gaussian_moments(both_mu, both_var, height)
        b2x, b2y, b1x, b1y = mean[:n], mean[n:], variance[:n], variance[n:]
    else:
        b2x, b1x = grid_gaussian_moments(mux, var, height)
        b2y, b1y = grid_gaussian_moments(muy, var, width)
    if rows is None:
        state.b2x, state.b2y, state.b1x, state.b1y = b2x, b2y, b1x, b1y
    else:
        state.b2x[rows], state.b2y[rows], state.b1x[rows], state.b1y[rows] = b2x, b2y, b1x, b1y


class HeuristicTwoPhase:
    """HC (2 Phase), Algorithm 1, over a batch of episodes (the :class:`BatchedPolicy` interface).

    Memory per episode (stored per axis for speed): the scout's belief ``b₂`` (posterior mean) and
    ``b₁`` (posterior variance), the likelihood's sufficient statistics (precision ``Λ`` and the
    precision-weighted sum of estimates), the gains, and the phase.

    :param options: scheme options; ``HCOptions(two_phase=False)`` is HC (MMSE).
    """

    name = "hc-2phase"
    _STATE = (
        "b2x",
        "b2y",
        "b1x",
        "b1y",
        "lam",
        "wx",
        "wy",
        "d_nominal",
        "d_used",
        "guide_phase2",
        "scout_phase2",
    )

    def __init__(self, options: HCOptions | None = None) -> None:
        self.options = options or HCOptions()
        if self.options.info != "shared":
            raise ValueError("this is the shared-knowledge scheme; info=decentralized is DecentralizedHC")
        if not self.options.two_phase:
            self.name = "hc-mmse"

    @property
    def shared_knowledge(self) -> str:
        """What the halves share beyond the channel (:mod:`effcomm.policies`): with ``power="genie"`` the
        scout knows the gain used (item 2), and the guide's gain reads the scout's belief (items 1, 3)."""
        genie = "the scout knows the gain used; " if self.options.power == "genie" else ""
        return genie + "the guide reads the scout's belief"

    # -- BatchedPolicy ----------------------------------------------------------------------------
    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Start ``n`` episodes: uniform prior on the grid, ``b₂ = (H/2, W/2)``, ``b₁ = ((G+1)²−1)/12``."""
        self.config = config
        self.noise_var = config.noise_var
        self.channel = make_channel(config)
        self.channel.require_coherent(self.name)
        self.t = 0
        self.b2x, self.b2y, self.b1x, self.b1y = uniform_prior(n, config)
        self.lam = np.zeros(n)
        self.wx, self.wy = np.zeros(n), np.zeros(n)
        self.d_nominal = np.zeros(n)
        self.d_used = np.zeros(n)
        self.guide_phase2 = np.zeros(n, dtype=bool)
        self.scout_phase2 = np.zeros(n, dtype=bool)
        #: Row indices whose Gaussian statistics (Λ, weighted sums) the next scout step leaves unchanged
        #: (None: all are updated); set by subclasses whose later messages are not HC messages.
        self.frozen: np.ndarray | None = None

    def keep(self, mask: np.ndarray) -> None:
        idx = np.flatnonzero(mask)
        for name in self._STATE:
            setattr(self, name, getattr(self, name).take(idx))

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """The guide's message ``m = d·(u_x + j u_y)`` with ``u = g − p`` (Algorithm 1)."""
        ux = obs.gx - obs.px
        uy = obs.gy - obs.py
        phase2 = self.guide_phase2
        if self.options.two_phase and self.config.context and self.t > 0:
            # ξ, computed by the guide from o₁; without context the scout cannot switch, nor does the guide.
            phase2 |= linf(ux, uy) <= self.config.k / 2.0
        d_nom = self._phase1_gain(obs.px, obs.py)
        if self.options.two_phase and phase2.any():
            rows = np.flatnonzero(phase2)
            exponent = np.minimum(self.d_nominal[rows] ** 2 / (16.0 * self.noise_var), _MAX_GAIN_EXPONENT)
            d_nom[rows] = 2.0 * np.exp(exponent)
        self.d_nominal = d_nom
        if self.options.power == "genie":
            norm_v = np.sqrt(ux * ux + uy * uy)
            d = np.minimum(d_nom, _UNIT / np.maximum(norm_v, 1e-300))
        else:
            d = d_nom
        m = np.empty(ux.shape[0], dtype=np.complex128)
        m.real = d * ux
        m.imag = d * uy
        if self.options.power == "clip":
            m = project_unit_disk(m)
        self.d_used = d  # the gain the scout divides by (known to the scout, as in the paper)
        return m

    def scout(self, obs: ScoutObservation) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """The scout's belief update and move (Algorithm 1); reads only o₂ = (m̂, p, ξ) and d."""
        px, py = obs.px, obs.py
        k = self.config.k
        phase2 = self.scout_phase2
        if self.options.two_phase and self.t > 0:
            phase2 |= obs.xi
        d = self.d_used
        inv_d = 1.0 / d
        # MVU estimate ĝ = p + m̂/d from this message; its precision per axis is 2d²/σ_z² (on a fading
        # channel with CSI: ĝ = p + (m̂/h)/d with precision 2d²|h|²/σ_z², effcomm.channel.equalise).
        precision = (2.0 / self.noise_var) * (d * d)
        mhat = obs.mhat
        h = self.channel.coherent_gain(obs.h, self.name)
        if h is not None:
            mhat, gain2 = equalise(mhat, h)
            precision = precision * gain2
        if self.frozen is not None:
            precision[self.frozen] = 0.0  # rows whose statistics a subclass keeps as they are
        self.lam += precision
        self.wx += precision * (px + mhat.real * inv_d)
        self.wy += precision * (py + mhat.imag * inv_d)
        inv_lam = 1.0 / self.lam
        mux = self.wx * inv_lam
        muy = self.wy * inv_lam
        self.t += 1

        def belief(rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
            self._update_belief(mux, muy, inv_lam, rows)
            return self.b2x, self.b2y

        tx, ty = move_targets(mux, muy, phase2, self.options.two_phase, self.config, belief)
        return np.clip(tx - px, -k, k), np.clip(ty - py, -k, k)

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The scout's memory for the running episodes (for rollouts): belief mean ``b2``, belief
        variance ``b1``, likelihood mean ``mu`` and variance ``var``, phase, and the gain used."""
        lam = np.maximum(self.lam, 1e-300)
        return {
            "b2": np.stack([self.b2x, self.b2y], axis=1),
            "b1": np.stack([self.b1x, self.b1y], axis=1),
            "mu": np.stack([self.wx / lam, self.wy / lam], axis=1),
            "var": 1.0 / lam,
            "phase": 1 + self.scout_phase2.astype(np.int64),
            "gain": self.d_used.copy(),
        }

    # -- internals ----------------------------------------------------------------------------------
    def _phase1_gain(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        ox = self.b2x - px
        oy = self.b2y - py
        if self.options.gain == "rms":
            sigma2 = ox * ox + oy * oy + self.b1x + self.b1y
            return 1.0 / np.sqrt(np.maximum(sigma2, 1e-300))
        sigma = expected_norm(np.stack([ox, oy], axis=1), np.stack([self.b1x, self.b1y], axis=1))
        return 1.0 / np.maximum(sigma, 1e-150)

    def _update_belief(
        self, mux: np.ndarray, muy: np.ndarray, var: np.ndarray, rows: np.ndarray | None
    ) -> None:
        update_grid_belief(self, self.config, mux, muy, var, rows)


class HeuristicMMSE(HeuristicTwoPhase):
    """HC (MMSE): phase 1 of Algorithm 1 only; never uses ξ.

    :param options: scheme options (``two_phase`` is forced to False).
    """

    name = "hc-mmse"

    def __init__(self, options: HCOptions | None = None) -> None:
        opts = options or HCOptions()
        super().__init__(HCOptions(two_phase=False, gain=opts.gain, power=opts.power, info=opts.info))
