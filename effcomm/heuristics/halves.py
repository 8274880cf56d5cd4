"""HC (MMSE) and HC (2 Phase) with ``info=decentralized``: a guide half and a scout half that share nothing.

The design is written down in :mod:`effcomm.heuristics.hc` (items 4–9 of its list); this module holds
the three pieces:

* :class:`PublicRecord` — the public rules: the gain of every use, computed from what both agents
  observe (the scout's positions p, the context bit ξ, the step count) and the game's parameters. Each
  half owns its *own* record and updates it from its *own* observations; the two copies agree because
  the inputs are the same numbers, not because they are shared.
* :class:`GuideHalf` — reads o₁ = (g, p) only, keeps a :class:`PublicRecord`, sends ``d·(g − p)``.
* :class:`ScoutHalf` — reads o₂ = (m̂, p, ξ) only, keeps a :class:`PublicRecord` and its own belief,
  decodes with a rule that knows the message may have been projected, and moves.

With ``pilot=N`` ≥ 1 (block Rayleigh fading without CSI only, where the one gain h ~ CN(0, 1) of the
episode is told to no one) steps 1 … N are pilots: the guide sends the known symbol 1, the scout stays
and estimates h by its MMSE estimate ``ĥ = Σ m̂/(N + σ_z²)`` (the conditional mean; its error variance
``σ_e² = σ_z²/(N + σ_z²)``, independent of ĥ), and from step N + 1 on both halves play the scheme as
if the episode had begun there (the public record never sees the pilot steps; the scout has not moved):
the scout equalises with ĥ as a CSI scout does with h,
``m̂/ĥ``, and weighs each use by ``2d²|ĥ|²/(σ_z² + σ_e²)``, the error of ĥ counted as noise of unit
power (|P(m)| ≤ 1, so it is an upper bound of the error's share).

:class:`DecentralizedHC` is the thin :class:`~effcomm.policies.BatchedPolicy` wrapper the evaluator
calls (``guide(o₁)``, ``scout(o₂)``, ``keep(mask)``): it owns one half of each kind and forwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from effcomm.channel import equalise, make_channel, project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation, linf
from effcomm.heuristics.hc import move_targets, uniform_prior, update_grid_belief

#: Exponent cap for the phase-2 gain recursion (the gain is bounded by the public bound anyway).
_MAX_GAIN_EXPONENT = 300.0
#: A move at least this fraction of k on an axis counts as "reached the step limit" (target beyond).
_AT_LIMIT = 1.0 - 1e-9


def require_pilot_channel(config: GuideScoutConfig, scheme: str) -> None:
    """Refuse, in one line, a pilot on any channel but block Rayleigh fading without CSI.

    :param config: the game. :param scheme: the scheme (for the message).
    """
    channel = make_channel(config)
    if not (channel.coherent and channel.fading == "block" and not channel.csi):
        raise ValueError(
            f"{scheme}: a pilot estimates one gain per episode: it needs block rayleigh fading without "
            f"CSI; got {channel.describe()}"
        )


@dataclass(frozen=True)
class PublicRules:
    """The free constants of the decentralized rules. The defaults were chosen on seed 1 (10⁴–2·10⁴
    episodes a point, −8…4 dB, 45 steps), never on seed 0; docs/results/heuristics/shared-vs-decentralized.md
    gives the grid that was tried.

    :param power_margin: κ₀ ≥ 1: the gain is ``d = 1/sqrt(κ·M)`` with ``M`` the public second moment of
        ``|g − p|`` and ``κ = clip(κ₀ + margin_per_db·SNR_dB, 1, max_margin)``; κ = 1 meets the average
        power exactly under the public belief, a larger κ projects fewer messages and spends less power.
    :param margin_per_db: the slope of κ in the SNR (dB): at low SNR the scheme needs every use's power
        to converge within the steps, at high SNR a projection (a biased estimate) costs more.
    :param max_margin: the largest κ.
    :param spread: c: half-width of the public interval around a settled scout, in public standard
        deviations ``sqrt(v)``.
    :param max_gain: a cap on the gain, so that an error of one cell is sent unprojected.
    :param censor_at: the scout takes a received symbol with ``|m̂| ≥ censor_at`` as possibly projected...
    :param censor_boost: ...and scales its estimate ``m̂/d`` by this factor (a projected message
        understates ``|g − p|``).
    :param stall_var: the stall rule: a scout that settled on its estimate (a move shorter than k on
        both axes) while the public variance per axis is at most ``stall_var`` should have arrived; the
        episode going on says it has not, so its estimate is biased. 0 turns the rule off.
    :param reset_var: ...both halves then set the public (and the scout its own) precision back to that
        of variance ``reset_var`` per axis (the scout keeps its mean), which lowers the gain and lets
        the next messages outweigh the biased ones.
    """

    power_margin: float = 2.0
    margin_per_db: float = 0.25
    max_margin: float = 3.0
    spread: float = 3.0
    max_gain: float = 1.0
    censor_at: float = 1.0
    censor_boost: float = 1.3
    stall_var: float = 0.2
    reset_var: float = 2.0

    def __post_init__(self) -> None:
        if not (self.power_margin >= 1.0 and self.max_margin >= 1.0):
            raise ValueError(f"power_margin must be >= 1, got {self.power_margin!r}")
        if not (self.spread > 0.0 and self.max_gain > 0.0 and self.censor_at > 0.0):
            raise ValueError("spread, max_gain and censor_at must be > 0")
        if not self.censor_boost >= 1.0:
            raise ValueError(f"censor_boost must be >= 1, got {self.censor_boost!r}")
        if not (self.stall_var >= 0.0 and self.reset_var > 0.0 and np.isfinite(self.margin_per_db)):
            raise ValueError("stall_var must be >= 0, reset_var > 0 and margin_per_db finite")

    def margin(self, snr_db: float) -> float:
        """κ for a game at ``snr_db``: ``clip(power_margin + margin_per_db·snr_db, 1, max_margin)``."""
        return float(np.clip(self.power_margin + self.margin_per_db * snr_db, 1.0, self.max_margin))


class PublicRecord:
    """What both agents know of an episode, and the gain it fixes (module docstring of ``hc.py``).

    Per episode, per axis: the public interval ``[lo, hi]`` that holds g with high probability, and
    whether the scout's last move settled on its estimate (a move shorter than k). Per episode: the
    public precision Λ (the sum of ``2d²/σ_z²`` over the uses so far, which does not depend on any
    received symbol), the phase, and the previous nominal gain (phase 2's recursion).

    :param config: the game's parameters. :param n: episodes. :param two_phase: HC (2 Phase)'s rules.
    :param rules: the constants.
    """

    _STATE = (
        "lo_x",
        "hi_x",
        "lo_y",
        "hi_y",
        "settled_x",
        "settled_y",
        "lam",
        "phase2",
        "d_nominal",
        "px",
        "py",
        "reset",
    )

    def __init__(self, config: GuideScoutConfig, n: int, two_phase: bool, rules: PublicRules) -> None:
        self.config = config
        self.two_phase = two_phase
        self.rules = rules
        self.noise_var = config.noise_var
        h, w = float(config.height), float(config.width)
        self.prior_var = (((h + 1) ** 2 - 1) / 12.0 + ((w + 1) ** 2 - 1) / 12.0) / 2.0
        self.t = 0
        self.lo_x, self.hi_x = np.zeros(n), np.full(n, h)
        self.lo_y, self.hi_y = np.zeros(n), np.full(n, w)
        self.settled_x = np.zeros(n, dtype=bool)
        self.settled_y = np.zeros(n, dtype=bool)
        self.lam = np.zeros(n)
        self.phase2 = np.zeros(n, dtype=bool)
        self.d_nominal = np.zeros(n)
        self.px = np.full(n, float(config.start[0]))
        self.py = np.full(n, float(config.start[1]))
        self.reset = np.zeros(n, dtype=bool)
        self.kappa = rules.margin(config.snr_db)  # κ of this game (PublicRules.margin)

    def keep(self, idx: np.ndarray) -> None:
        for name in self._STATE:
            setattr(self, name, getattr(self, name).take(idx))

    def variance(self) -> np.ndarray:
        """The public variance per axis of the scout's Gaussian statistic, ``1/(1/v₀ + Λ)``."""
        return 1.0 / (1.0 / self.prior_var + self.lam)

    def gain(self, px: np.ndarray, py: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Update the record with this step's public observations (p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾) and return the gain
        ``d⁽ᵗ⁾`` of this use; then count the use in Λ. Both halves call it once per step."""
        cfg = self.config
        k = cfg.k
        half_width = self.rules.spread * np.sqrt(self.variance())
        if self.t > 0:
            self._after_move(
                px, self.px, self.lo_x, self.hi_x, self.settled_x, half_width, k, float(cfg.height)
            )
            self._after_move(
                py, self.py, self.lo_y, self.hi_y, self.settled_y, half_width, k, float(cfg.width)
            )
            if cfg.context:
                # ξ⁽ᵗ⁻¹⁾ = 1 says ‖g − p‖∞ ≤ k/2 exactly; ξ = 0 is not used.
                for p, lo, hi in ((px, self.lo_x, self.hi_x), (py, self.lo_y, self.hi_y)):
                    a = np.where(xi, np.maximum(lo, p - k / 2.0), lo)
                    b = np.where(xi, np.minimum(hi, p + k / 2.0), hi)
                    bad = a > b  # the interval missed g: ξ is exact, keep its box
                    lo[:] = np.where(bad, p - k / 2.0, a)
                    hi[:] = np.where(bad, p + k / 2.0, b)
                if self.two_phase:
                    self.phase2 |= xi
            self._stall(px, py)
        self.px, self.py = px.copy(), py.copy()
        mx = self._second_moment(px, self.lo_x, self.hi_x, self.settled_x)
        my = self._second_moment(py, self.lo_y, self.hi_y, self.settled_y)
        d = 1.0 / np.sqrt(np.maximum(self.kappa * (mx + my), 1e-300))
        d = np.minimum(d, self.rules.max_gain)
        if self.two_phase and self.phase2.any():
            rows = np.flatnonzero(self.phase2)
            exponent = np.minimum(self.d_nominal[rows] ** 2 / (16.0 * self.noise_var), _MAX_GAIN_EXPONENT)
            nominal = d.copy()
            nominal[rows] = 2.0 * np.exp(exponent)  # Algorithm 1's recursion on the previous nominal gain
            self.d_nominal = nominal
            d[rows] = np.minimum(d[rows], nominal[rows])
        else:
            self.d_nominal = d.copy()
        self.lam = self.lam + (2.0 / self.noise_var) * d * d
        self.t += 1
        return d

    def reset_precision(self) -> float:
        """The precision Λ of the stall rule's reset (variance ``reset_var`` with the prior's)."""
        return max(1.0 / self.rules.reset_var - 1.0 / self.prior_var, 0.0)

    def _stall(self, px: np.ndarray, py: np.ndarray) -> None:
        """A scout that settled on its estimate although the public variance says it should have
        arrived (it has not: the episode goes on) is stuck on a biased estimate: the public precision
        drops back to that of variance ``reset_var`` and the interval widens around the scout."""
        rules = self.rules
        if not rules.stall_var > 0.0:
            return
        self.reset = self.settled_x & self.settled_y & (self.variance() <= rules.stall_var)
        if not self.reset.any():
            return
        rows = np.flatnonzero(self.reset)
        self.lam[rows] = self.reset_precision()
        hw = rules.spread * np.sqrt(rules.reset_var)
        for p, lo, hi, size in (
            (px, self.lo_x, self.hi_x, float(self.config.height)),
            (py, self.lo_y, self.hi_y, float(self.config.width)),
        ):
            lo[rows] = np.maximum(p[rows] - hw, 0.0)
            hi[rows] = np.minimum(p[rows] + hw, size)

    @staticmethod
    def _after_move(
        p: np.ndarray,
        p_prev: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        settled: np.ndarray,
        half_width: np.ndarray,
        k: float,
        size: float,
    ) -> None:
        """One axis: a move shorter than k landed on the scout's estimate; a move of k says only
        "beyond" (the estimate is past the new position in the direction moved)."""
        step = p - p_prev
        at_limit = np.abs(step) >= _AT_LIMIT * k
        settled[:] = ~at_limit
        near_lo, near_hi = np.maximum(p - half_width, 0.0), np.minimum(p + half_width, size)
        up = at_limit & (step > 0)
        down = at_limit & (step < 0)
        new_lo = np.where(settled, near_lo, np.where(up, np.maximum(lo, near_lo), lo))
        new_hi = np.where(settled, near_hi, np.where(down, np.minimum(hi, near_hi), hi))
        # An interval that no longer holds the scout's estimate: reopen it towards the world's edge.
        new_hi = np.where(up & (new_lo > new_hi), size, new_hi)
        new_lo = np.where(down & (new_lo > new_hi), 0.0, new_lo)
        lo[:], hi[:] = new_lo, new_hi

    def _second_moment(
        self, p: np.ndarray, lo: np.ndarray, hi: np.ndarray, settled: np.ndarray
    ) -> np.ndarray:
        """E(g − p)² on one axis under the public belief: the public variance where the scout settled,
        else g uniform on ``[lo, hi]``."""
        a, b = lo - p, hi - p
        width = b - a
        uniform = np.where(width > 1e-9, (b * b + a * b + a * a) / 3.0, a * a)
        return np.where(settled, np.minimum(self.variance(), uniform), uniform)


class GuideHalf:
    """The guide of decentralized HC: reads o₁ = (g, p) only.

    :param two_phase: HC (2 Phase) (else HC (MMSE)). :param rules: the public rules' constants.
    :param pilot: the first ``pilot`` steps send the pilot symbol 1 (module docstring).
    """

    def __init__(self, two_phase: bool, rules: PublicRules, pilot: int = 0) -> None:
        self.two_phase = two_phase
        self.rules = rules
        self.pilot = pilot

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.config = config
        if self.pilot:
            require_pilot_channel(config, "hc (decentralized)")
        self.record = PublicRecord(config, n, self.two_phase, self.rules)
        self.d = np.zeros(n)
        self.pilot_due = int(self.pilot)

    def keep(self, idx: np.ndarray) -> None:
        self.record.keep(idx)
        self.d = self.d.take(idx)

    def act(self, obs: GuideObservation) -> np.ndarray:
        """``m = P(d·(u_x + j u_y))``, ``u = g − p``, with the public gain d (the pilot 1 first)."""
        if self.pilot_due:
            self.pilot_due -= 1
            return np.ones(obs.gx.shape[0], dtype=np.complex128)
        ux = obs.gx - obs.px
        uy = obs.gy - obs.py
        xi = linf(ux, uy) <= self.config.k / 2.0  # ξ⁽ᵗ⁻¹⁾, which the scout observes
        self.d = self.record.gain(obs.px, obs.py, xi)
        m = np.empty(ux.shape[0], dtype=np.complex128)
        m.real = self.d * ux
        m.imag = self.d * uy
        return project_unit_disk(m)


class ScoutHalf:
    """The scout of decentralized HC: reads o₂ = (m̂, p, ξ) only.

    Its belief is HC's (module docstring of ``hc.py``): Gaussian sufficient statistics of its
    estimates (precision Λ and the precision-weighted sum), the grid posterior's mean ``b₂`` and
    variance ``b₁``; phase 2 moves to the grid point nearest the likelihood's mean.

    :param two_phase: HC (2 Phase) (else HC (MMSE)). :param rules: the public rules' constants.
    :param pilot: the first ``pilot`` steps are pilots from which the scout estimates h (module docstring).
    """

    _STATE = ("b2x", "b2y", "b1x", "b1y", "lam", "wx", "wy", "d", "h_hat")

    def __init__(self, two_phase: bool, rules: PublicRules, pilot: int = 0) -> None:
        self.two_phase = two_phase
        self.rules = rules
        self.pilot = pilot

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.config = config
        self.noise_var = config.noise_var
        self.channel = make_channel(config)
        if self.pilot:
            require_pilot_channel(config, "hc (decentralized)")
        else:
            self.channel.require_coherent("hc (decentralized)")
        self.pilot_due = int(self.pilot)
        #: The sum of the pilots received, then (after the last) the MMSE estimate ĥ of h; σ_e², its error.
        self.h_hat = np.zeros(n, dtype=np.complex128)
        self.error_var = self.noise_var / (self.pilot + self.noise_var) if self.pilot else 0.0
        self.record = PublicRecord(config, n, self.two_phase, self.rules)
        self.b2x, self.b2y, self.b1x, self.b1y = uniform_prior(n, config)
        self.lam = np.zeros(n)
        self.wx, self.wy = np.zeros(n), np.zeros(n)
        self.d = np.zeros(n)

    def keep(self, idx: np.ndarray) -> None:
        self.record.keep(idx)
        for name in self._STATE:
            setattr(self, name, getattr(self, name).take(idx))

    def act(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        """Decode this use with the public gain, update the belief, move (after the pilot, if any)."""
        if self.pilot_due:  # ĥ = E[h | m̂…] for the pilot symbol 1 and h ~ CN(0, 1); the scout stays
            self.pilot_due -= 1
            self.h_hat = self.h_hat + np.asarray(obs.mhat, dtype=np.complex128)
            if not self.pilot_due:
                self.h_hat = self.h_hat / (self.pilot + self.noise_var)
            zero = np.zeros(self.h_hat.shape[0])
            return zero, zero.copy()
        px, py = obs.px, obs.py
        k = self.config.k
        xi = obs.xi & self.config.context
        d = self.d = self.record.gain(px, py, xi)
        phase2 = self.record.phase2
        if self.record.reset.any():  # the public stall rule: widen the belief, keep its mean
            rows = np.flatnonzero(self.record.reset)
            lam_reset = self.record.reset_precision()
            scale = lam_reset / self.lam[rows]
            self.lam[rows] = lam_reset
            self.wx[rows] *= scale
            self.wy[rows] *= scale
        precision = (2.0 / self.noise_var) * (d * d)
        mhat = obs.mhat
        if self.pilot:  # equalise with ĥ; its error counts as noise of (at most) unit signal power
            mhat, gain2 = equalise(mhat, self.h_hat)
            precision = (2.0 / (self.noise_var + self.error_var)) * (d * d) * gain2
        else:
            h = self.channel.coherent_gain(obs.h, "hc (decentralized)")
            if h is not None:  # fading with CSI: equalise, weigh the use by |h|² (the public record does not)
                mhat, gain2 = equalise(mhat, h)
                precision = precision * gain2
        rules = self.rules
        inv_d = 1.0 / d
        if rules.censor_boost != 1.0:
            # A received symbol this large may be a projected one, whose m̂/d understates |g − p|.
            inv_d = np.where(np.abs(mhat) >= rules.censor_at, rules.censor_boost * inv_d, inv_d)
        self.lam = self.lam + precision
        self.wx = self.wx + precision * (px + mhat.real * inv_d)
        self.wy = self.wy + precision * (py + mhat.imag * inv_d)
        inv_lam = 1.0 / self.lam
        mux, muy = self.wx * inv_lam, self.wy * inv_lam

        def belief(rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
            self._update_belief(mux, muy, inv_lam, rows)
            return self.b2x, self.b2y

        tx, ty = move_targets(mux, muy, phase2, self.two_phase, self.config, belief)
        return np.clip(tx - px, -k, k), np.clip(ty - py, -k, k)

    def _update_belief(
        self, mux: np.ndarray, muy: np.ndarray, var: np.ndarray, rows: np.ndarray | None
    ) -> None:
        update_grid_belief(self, self.config, mux, muy, var, rows)


class Halves:
    """A :class:`~effcomm.policies.BatchedPolicy` made of a guide half and a scout half that share no
    state: it forwards ``guide(o₁)`` to one and ``scout(o₂)`` to the other (the subclass builds them)."""

    name: str
    #: Nothing is shared beyond the channel (:mod:`effcomm.policies`).
    shared_knowledge = ""
    guide_half: GuideHalf | Any
    scout_half: ScoutHalf | Any

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.guide_half.reset(n, config)
        self.scout_half.reset(n, config)

    def keep(self, mask: np.ndarray) -> None:
        idx = np.flatnonzero(mask)
        self.guide_half.keep(idx)
        self.scout_half.keep(idx)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        return np.asarray(self.guide_half.act(obs))

    def scout(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        ax, ay = self.scout_half.act(obs)
        return ax, ay


class DecentralizedHC(Halves):
    """HC (MMSE) or HC (2 Phase) with ``info=decentralized``: the :class:`BatchedPolicy` the evaluator
    calls, owning a :class:`GuideHalf` and a :class:`ScoutHalf` that share no state.

    :param two_phase: HC (2 Phase) (else HC (MMSE)). :param rules: the public rules' constants.
    :param pilot: pilot steps first, from which the scout estimates h (block fading without CSI).
    """

    def __init__(self, two_phase: bool = True, rules: PublicRules | None = None, pilot: int = 0) -> None:
        self.rules = rules or PublicRules()
        self.two_phase = two_phase
        self.pilot = pilot
        self.name = ("hc-2phase" if two_phase else "hc-mmse") + ":info=decentralized"
        if pilot:
            self.name += f",pilot={pilot}"
        self.guide_half = GuideHalf(two_phase, self.rules, pilot)
        self.scout_half = ScoutHalf(two_phase, self.rules, pilot)
