"""HC (Search)'s phase-1 options: the estimate-referenced message and the ξ = 0 update of the belief.

Phase 1 is HC's (Algorithm 1): the scout's belief is a Gaussian likelihood ``N(μ, 1/Λ)`` per axis
(precision ``Λ`` shared by the axes, ``μ = w/Λ``) whose grid moments are ``b₂``, ``b₁``. Two options of
:class:`~effcomm.heuristics.search.SearchOptions` change it (docs/search.md, "Phase 1"):

* ``reference`` — the guide sends the error of the scout's *estimate* ``q`` (its belief mean ``b₂`` after
  the last step) instead of its position: ``m = d·(g − q)``. The guide learns ``q`` from the scout's
  move: the scout steps to ``q`` when it is within reach, and otherwise takes a step a hair shorter than
  ``k`` whose length encodes how far ``q`` is (:func:`encode_step`, inverted by :func:`decode_step`).
  The nominal gain is ``gain_scale / σ_q`` with ``σ_q²`` computed from the precision of the messages
  the guide itself sent (:func:`reference_variance`).
* ``xi_phase1`` — every phase-1 step observes ξ = 0 at the scout's position: the scout multiplies its
  Gaussian belief by the indicator of "outside the context box" and replaces the product by the
  Gaussian with its per-axis means and the mean of its per-axis variances (moment matching,
  :func:`outside_box_moments`). A Gaussian whose mass sits mostly inside the box is thereby told that it
  is wrong: its variance grows, so the next messages move it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "MOVE_BAND",
    "MOVE_SCALE",
    "decode_step",
    "decode_target",
    "encode_step",
    "outside_box_moments",
    "prior_variance",
    "reference_variance",
]

#: Steps up to ``k − MOVE_BAND`` are the target offset itself; longer offsets map monotonically onto
#: ``(k − MOVE_BAND, k)`` with scale ``MOVE_SCALE`` (an offset of 512 is then decoded to about 1e-8).
MOVE_BAND = 1.0 / 16.0
MOVE_SCALE = 64.0
#: Standardised distances are clipped to ±Z_FAR (the normal's mass beyond is below 1e-300).
Z_FAR = 38.0
_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def encode_step(e: np.ndarray, k: float) -> np.ndarray:
    """The scout's step towards a target ``e`` away (one axis): ``e`` itself when ``|e| ≤ k − MOVE_BAND``,
    else ``±(k − B + B·x/(x + S))`` with ``x = |e| − (k − B)`` (``B``, ``S``: :data:`MOVE_BAND`,
    :data:`MOVE_SCALE`), a step shorter than ``k`` from which :func:`decode_step` recovers ``e``.

    :param e: target minus position.
    :param k: the largest step.
    """
    out = np.empty(np.shape(e))
    _encode(np.ascontiguousarray(e, dtype=np.float64), float(k), out)
    return out


def decode_step(a: np.ndarray, k: float) -> np.ndarray:
    """The target offset of a step ``a`` made by :func:`encode_step` (its inverse).

    :param a: the step actually taken (new position minus old, one axis).
    :param k: the largest step.
    """
    out = np.empty(np.shape(a))
    _decode(np.ascontiguousarray(a, dtype=np.float64), float(k), out)
    return out


def decode_target(prev: np.ndarray, cur: np.ndarray, k: float) -> np.ndarray:
    """The target of the scout's last step from its last two positions, ``prev + decode(cur − prev)``.

    :param prev: position before the step (one axis). :param cur: position after it.
    :param k: the largest step.
    """
    out = np.empty(np.shape(cur))
    _decode(np.ascontiguousarray(cur - prev), float(k), out)
    out += prev
    return out


@njit(cache=True, error_model="numpy")
def _encode(e: np.ndarray, k: float, out: np.ndarray) -> None:  # pragma: no cover  (compiled)
    lim = k - MOVE_BAND
    for i in range(e.shape[0]):
        x = abs(e[i]) - lim
        out[i] = e[i] if x <= 0.0 else math.copysign(lim + MOVE_BAND * x / (x + MOVE_SCALE), e[i])


@njit(cache=True, error_model="numpy")
def _decode(a: np.ndarray, k: float, out: np.ndarray) -> None:  # pragma: no cover  (compiled)
    lim = k - MOVE_BAND
    top = MOVE_BAND * (1.0 - 1e-9)
    for i in range(a.shape[0]):
        y = abs(a[i]) - lim
        if y <= 0.0:
            out[i] = a[i]
        else:
            y = min(y, top)
            out[i] = math.copysign(lim + MOVE_SCALE * y / (MOVE_BAND - y), a[i])


def prior_variance(size: float) -> float:
    """Variance of the uniform prior on the ``size + 1`` grid points of one axis, ``((G+1)² − 1)/12``.

    :param size: the world's size along the axis (H or W).
    """
    return ((size + 1.0) ** 2 - 1.0) / 12.0


def reference_variance(lam: np.ndarray, v0x: float, v0y: float) -> np.ndarray:
    """``σ_q²``: the two axes' variances of a belief with prior variances ``v0x``, ``v0y`` (the uniform
    prior's, taken as Gaussian) and message precision ``lam``, ``1/(1/v₀ + Λ)`` per axis, summed.

    :param lam: precision of the messages sent so far (Σ 2d²/σ_z²).
    :param v0x: prior variance along x. :param v0y: along y.
    """
    return 1.0 / (1.0 / v0x + lam) + 1.0 / (1.0 / v0y + lam)


def outside_box_moments(
    lam: np.ndarray,
    wx: np.ndarray,
    wy: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    half_k: float,
    height: float,
    width: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The belief after ξ = 0 at ``p``: ``N(μ, 1/Λ)·1{g ∉ box}`` moment-matched to ``N(μ', v')``.

    The box is the integer cells with ``‖g − p‖∞ ≤ k/2``, per axis the interval ``[lo − ½, hi + ½]``;
    where it reaches the world's edge it is extended to infinity (no cell lies beyond, so that mass goes
    too). ``μ'`` is the per-axis mean of the product, ``v'`` the mean of its two per-axis variances, but
    never less than ``1/Λ`` (a box in the belief's tail would narrow it a little; the belief is kept
    as wide as the messages made it). Per row (compiled; :func:`_outside_box_row`).

    :param lam: precision ``Λ`` (> 0). :param wx: ``Λ·μ_x``. :param wy: ``Λ·μ_y``.
    :param px: scout position, x. :param py: y. :param half_k: ``k/2``.
    :param height: world height. :param width: world width.
    :returns: ``(Λ', Λ'μ'_x, Λ'μ'_y)`` (new arrays).
    """
    lam, wx, wy = (np.array(v, dtype=np.float64, copy=True) for v in (lam, wx, wy))
    px, py = (np.ascontiguousarray(v, dtype=np.float64) for v in (px, py))
    _outside_box_rows(lam, wx, wy, px, py, float(half_k), float(height), float(width))
    return lam, wx, wy


@njit(cache=True, inline="always", error_model="numpy")
def _interval(mu: float, s: float, p: float, half_k: float, size: float) -> tuple[float, float, float]:
    """One axis of the box for N(μ, s²): its mass, ∫(x − μ)N and ∫(x − μ)²N over the interval."""
    lo = math.ceil(p - half_k)
    hi = math.floor(p + half_k)
    a = -Z_FAR if lo <= 0.0 else min(max((lo - 0.5 - mu) / s, -Z_FAR), Z_FAR)
    b = Z_FAR if hi >= size else min(max((hi + 0.5 - mu) / s, -Z_FAR), Z_FAR)
    mass = 0.5 * (math.erfc(a * _INV_SQRT2) - math.erfc(b * _INV_SQRT2))
    pa = math.exp(-0.5 * a * a) * _INV_SQRT_2PI
    pb = math.exp(-0.5 * b * b) * _INV_SQRT_2PI
    return mass, s * (pa - pb), s * s * (mass + a * pa - b * pb)


@njit(cache=True, error_model="numpy")
def _outside_box_rows(
    lam: np.ndarray,
    wx: np.ndarray,
    wy: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    half_k: float,
    height: float,
    width: float,
) -> None:  # pragma: no cover  (compiled)
    """:func:`outside_box_moments` in place, one row at a time."""
    for r in range(lam.shape[0]):
        v = 1.0 / lam[r]
        s = math.sqrt(v)
        mux = wx[r] / lam[r]
        muy = wy[r] / lam[r]
        mass_x, f1x, f2x = _interval(mux, s, px[r], half_k, height)
        mass_y, f1y, f2y = _interval(muy, s, py[r], half_k, width)
        outside = 1.0 - mass_x * mass_y
        if not outside > 1e-300:
            continue  # (the belief lies wholly in the box: ξ = 0 is impossible under it; kept)
        dx = -(mass_y * f1x) / outside  # E[x − μ | outside]
        dy = -(mass_x * f1y) / outside
        var = 0.5 * (
            max((v - mass_y * f2x) / outside - dx * dx, 0.0)
            + max((v - mass_x * f2y) / outside - dy * dy, 0.0)
        )
        lam_new = 1.0 / var if var > v else lam[r]
        lam[r] = lam_new
        wx[r] = lam_new * (mux + dx)
        wy[r] = lam_new * (muy + dy)
