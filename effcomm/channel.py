"""The channel between the guide and the scout: one interface, :class:`Channel`, and its channels.

The guide transmits one complex symbol ``m`` per step under the per-use power constraint |m|² ≤ 1,
enforced by the projection ``P`` onto the unit disk (:func:`project_unit_disk`, the one projection of
the project). A channel is the map from ``P(m)`` to the received ``m̂`` given one step's *realisation*,
the random draw of that step:

* :class:`AWGNChannel` (paper Sec. III): ``m̂ = P(m) + z``, ``z ~ CN(0, σ_z²)``; the realisation is ``z``.
* :class:`RayleighChannel`: ``m̂ = h·P(m) + z`` with ``h ~ CN(0, 1)`` (E|h|² = 1, so the SNR is the
  average SNR), drawn every step (``fading="fast"``) or once per episode (``fading="block"``); the
  realisation is ``(h, z)``. With ``csi=True`` the scout (the receiver) observes h, else it does not.
* :class:`BinarySymmetricChannel` and :class:`BinaryErasureChannel` (Sionna's names), and
  :class:`ZChannel` (``"zc"``: only a +1 is flipped, to −1, with probability ``pb``): ``bits`` binary
  channel uses a step. The guide's message is ``bits`` real numbers whose signs ``x ∈ {−1, +1}`` are sent
  (there is no power constraint: every use carries one unit-energy bit); the BSC flips each with
  probability ``pb`` (m̂ = ±x), the BEC erases each with probability ``pb`` (m̂ = x or 0). The realisation
  is the flip (erasure) mask, drawn from the environment's standard normals as ``ε < Φ⁻¹(pb)``.

In every channel ``σ_z² = 10^(−SNR/10)`` for the unit power budget (:func:`noise_variance`, and per axis
:func:`noise_std_per_axis`: the one formula for σ_z). The environment owns the randomness: it draws
standard normals from its episode streams (:mod:`effcomm.envs.streams`) and the channel turns them into a
:class:`Realisation` (:meth:`Channel.realisation`); :meth:`Channel.apply` is then the one function that
maps ``(m, realisation)`` to ``m̂``, with ``xp=numpy`` on complex arrays (what the game applies) and with
``xp=torch`` on real ``(..., 2)`` tensors (Re, Im) (the learner's differentiable channel layer, Eq. 13,
:mod:`effcomm.torch_channel`, through which gradients flow back into the transmitter).

What each end is told: the receiver's side information is :meth:`Channel.receiver_info` (``{"h": h}`` for
a Rayleigh channel with CSI, nothing otherwise); the guide is never told the realisation. A heuristic
asks :meth:`Channel.coherent_gain` for the per-use gain its estimator may use (``|h|²``, or 1 on AWGN) and
the channel refuses, with a one-line ``ValueError``, where a coherent estimator cannot work (a fading
channel without CSI). Names follow Sionna's where they serve: ``no`` is the noise variance σ_z² (Sionna's
``AWGN`` layer's ``no``), ``ebno_db``-style dB values are plain floats here (``snr_db``).

:func:`make_channel` builds a config's channel (``GuideScoutConfig.channel`` and its parameters)
through the registry :data:`CHANNELS`: each channel class is registered with :func:`register_channel` and
declares what the rest of the project asks of a channel (its config ``parameters``, whether it
``sends_bits``, its figure ``tag`` and its inverse, Fig. 1's ``axis_label``, the binary channels' gumbel
relaxation ``soft_apply``), so that a new channel is one class plus its heuristic receivers
(docs/channels.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, TypeVar, cast

import numpy as np

if TYPE_CHECKING:  # torch is only needed for the differentiable face
    import torch

SNR_DB_MIN = -60.0
SNR_DB_MAX = 60.0
_INSIDE = 1.0 - 4.0 * np.finfo(np.float64).eps
_SQRT_HALF = math.sqrt(0.5)
#: The standard deviation of Re h and of Im h of a Rayleigh gain ``h ~ CN(0, 1)``:
#: ``h = FADING_STD·(ε_re + j ε_im)``.
FADING_STD = _SQRT_HALF

#: A channel's name as a config gives it (``GuideScoutConfig.channel``): one of :func:`channel_names`.
ChannelName = str
#: How often a Rayleigh channel's gain is drawn.
Fading = Literal["fast", "block"]
#: The config fields a channel may take as its parameters (besides ``snr_db``), in the config's order.
PARAMETER_FIELDS: tuple[str, ...] = ("fading", "csi", "bits", "pb")
#: The most channel uses (bits) a step of a binary channel may have.
BITS_MAX = 64
FADING_KINDS: tuple[str, ...] = ("fast", "block")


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
    """σ_z² = 10^(-SNR/10) for a unit power budget (paper Sec. III); Sionna's ``no``.

    :param snr_db: signal-to-noise ratio in dB (the average SNR on a fading channel).
    """
    return 10.0 ** (-validate_snr_db(snr_db) / 10.0)


def noise_std_per_axis(snr_db: Any) -> Any:
    """σ_z/√2 = √(10^(−SNR/10)/2), the standard deviation of Re z and of Im z: the one formula for σ_z.

    A Python number gives a float (computed with :mod:`math`), an array one value per entry (with numpy),
    each exactly as the game has always computed it.

    :param snr_db: SNR in dB, a number or an array (e.g. each row's SNR with ``snr_db_range``).
    """
    if isinstance(snr_db, int | float | np.floating) and not isinstance(snr_db, bool):
        return math.sqrt(10.0 ** (-float(snr_db) / 10.0) / 2.0)
    return np.sqrt(10.0 ** (-np.asarray(snr_db, dtype=np.float64) / 10.0) / 2.0)


def project_unit_disk(m: Any, xp: Any = np) -> Any:
    """P: project symbols onto the unit disk, so that |m|² ≤ 1 holds (the one projection).

    With ``xp=numpy`` (the default) ``m`` is complex; symbols inside are returned unchanged and symbols
    outside are scaled to a hair below modulus one, so that rounding never leaves |m|² above 1. With
    ``xp=torch`` ``m`` is a real ``(..., 2)`` tensor (Re, Im) and the projection is ``m / max(|m|, 1)``,
    differentiable.

    :param m: transmitted symbols. :param xp: array namespace, ``numpy`` or ``torch``.
    """
    if xp is not np:
        return m / xp.clamp(xp.linalg.vector_norm(m, dim=-1, keepdim=True), min=1.0)
    m = np.asarray(m, dtype=np.complex128)
    power = m.real * m.real + m.imag * m.imag
    if not (power > 1.0).any():  # nothing to project (NaN included: it stays NaN either way)
        return m
    scale = np.where(power > 1.0, _INSIDE / np.sqrt(np.maximum(power, 1.0)), 1.0)
    return m * scale


def complex_normal(eps: np.ndarray, std_per_axis: Any = _SQRT_HALF) -> np.ndarray:
    """``s·(ε_re + j ε_im)`` from standard normals whose last axis is 2 (a CN(0, 2s²) draw).

    Each part is the single product ``s·ε`` (no complex multiplication), so the AWGN noise is exactly the
    per-axis ``(σ_z/√2)·ε`` the game has always added.

    :param eps: real standard normals ``(..., 2)``. :param std_per_axis: s, a number or one per row.
    """
    eps = np.asarray(eps, dtype=np.float64)
    out = np.empty(eps.shape[:-1], dtype=np.complex128)
    out.real = std_per_axis * eps[..., 0]
    out.imag = std_per_axis * eps[..., 1]
    return out


@dataclass(frozen=True)
class Realisation:
    """One step's draw of the channel, for every row.

    numpy: complex arrays ``(n,)``; torch: real tensors ``(..., 2)`` (Re, Im).

    :param z: the noise ``z ~ CN(0, σ_z²)``.
    :param h: the fading gain (None on AWGN).
    """

    z: Any
    h: Any = None
    #: The binary channels' mask ``(n, bits)``: the flipped (BSC) or erased (BEC) uses.
    mask: Any = None


class Channel:
    """The channel interface (module docstring). A new channel is one subclass plus its heuristic
    receivers; the game, the wrappers and the learners use only these members.

    What a channel class declares (class attributes, read by the config, the figures, the zoo and the
    learners; :func:`register_channel` makes it nameable):

    :attr name: the config's name of the channel (``GuideScoutConfig.channel``).
    :attr parameters: the config fields it takes besides ``snr_db`` (a subset of
        :data:`PARAMETER_FIELDS`, e.g. ``("fading", "csi")``); a config keeps the others at their defaults.
    :attr sends_bits: the guide sends ``bits`` signs a step (no SNR: ``snr_db`` is not used, Fig. 1 is
        drawn against ``pb``), else one complex symbol.
    :attr axis_label: Fig. 1's x label.
    :attr coherent: ``m̂ = h·P(m) + z`` with ``h = 1`` (no fading) or the gain the scout may be told:
        the model HC's coherent receivers assume (:meth:`require_coherent` refuses the others).
    :attr bit_errors: a binary channel's errors as HC (Bits) decodes them: ``"flip"`` (each use flipped
        with probability pb, whatever its sign), ``"erasure"`` (erased with probability pb), or None
        (HC (Bits) has no receiver for it and refuses it).
    :attr fading: ``None`` (no gain), ``"fast"`` (standard normals for h every step) or ``"block"``
        (once per episode): what the environment draws besides z. A class whose default is not None is
        a fading channel.
    :attr csi: whether the receiver observes the gain h.
    """

    name: ClassVar[str]
    parameters: ClassVar[tuple[str, ...]] = ()
    sends_bits: ClassVar[bool] = False
    axis_label: ClassVar[str] = "SNR (dB)"
    coherent: ClassVar[bool] = False
    bit_errors: ClassVar[str | None] = None
    fading: Fading | None = None
    csi: bool = False
    snr_db: float
    #: Real channel uses a step for a binary channel (the message is ``(n, bits)`` reals), 0 for a
    #: complex channel (the message is one complex symbol a row).
    bits: int = 0

    @classmethod
    def from_config(cls, config: Any, snr_db: float) -> Channel:
        """The channel of a config: the class built from ``snr_db`` (not for a channel that sends bits)
        and the config's values of :attr:`parameters`.

        :param config: a :class:`~effcomm.envs.config.GuideScoutConfig` (or anything with the fields).
        :param snr_db: the SNR to use (the config's, or a row's drawn from ``snr_db_range``).
        """
        params = {name: getattr(config, name) for name in cls.parameters}
        build = cast(Callable[..., Channel], cls)
        return build(**params) if cls.sends_bits else build(snr_db=snr_db, **params)

    def tag(self) -> str:
        """The channel's part of a figure's file name and its zoo index name (``fig1_<tag>.png``): its name
        and the parameters a trained policy is specific to (``rayleigh-fast-csi``, ``bsc-8``); ``""`` on
        AWGN. Inverted by :meth:`fields_from_tag`."""
        return self.name

    @classmethod
    def fields_from_tag(cls, rest: str) -> dict[str, Any]:
        """The config fields (besides ``channel``) that :meth:`tag` names: the inverse of :meth:`tag`.

        :param rest: the tag after ``"<name>-"`` (``""`` for a tag that is the name alone).
        :raises ValueError: a tag this class never makes (checked again by the caller, who makes the tag
            again from the fields).
        """
        if rest:
            raise ValueError(f"the {cls.name} channel's tag is {cls.name!r} alone, got {rest!r} after it")
        return {}

    @classmethod
    def tag_pattern(cls) -> str:
        """What :meth:`tag` makes, for a message: ``rayleigh-<fast|block>-<csi|nocsi>``, ``bsc-<bits>``."""
        return cls.name

    @classmethod
    def tag_error(cls, rest: str) -> ValueError:
        """The one-line refusal of a tag whose part after the name (``rest``) this class never makes."""
        return ValueError(f"a {cls.name} tag is {cls.tag_pattern()!r}, got {rest!r} after {cls.name!r}")

    def title(self) -> str:
        """The channel as figures' titles and messages name it, without the operating point that is a
        figure's axis (``pb``): ``rayleigh (fast, CSI)``, ``bsc (8 bits)``."""
        return self.describe()

    def soft_apply(self, soft_x: Any, e: Any) -> Any:
        """A binary channel's relaxed m̂ (the ``gumbel`` relaxation of
        :class:`~effcomm.torch_channel.ChannelLayer`): its :meth:`apply` with the signs relaxed to
        ``soft_x = tanh(m/τ)`` and the mask to the relaxed ``e ∈ (0, 1)``.

        :param soft_x: ``(..., bits)`` relaxed signs. :param e: ``(..., bits)`` relaxed mask.
        :raises ValueError: one line, for a channel without a relaxation.
        """
        raise ValueError(
            f"the {self.describe()} channel has no gumbel relaxation (use binary_relaxation=ste)"
        )

    @property
    def normals_per_step(self) -> int:
        """Standard normals a row of the environment's main stream gives each step: 2 (Re z, Im z), or one
        per bit for a binary channel."""
        return self.bits or 2

    @property
    def realisation_key(self) -> str:
        """The observation key of the step's main realisation: ``"noise"`` (z), or the binary channels'
        ``"flips"`` / ``"erasures"``."""
        return "noise"

    @property
    def noise_var(self) -> float:
        """σ_z², the total (complex) noise variance (Sionna's ``no``)."""
        return noise_variance(self.snr_db)

    @property
    def no(self) -> float:
        """σ_z² under Sionna's name."""
        return self.noise_var

    @property
    def noise_std_per_axis(self) -> float:
        """σ_z/√2, the standard deviation of Re z and of Im z."""
        return float(noise_std_per_axis(float(self.snr_db)))

    def realisation(self, eps_z: np.ndarray, eps_h: np.ndarray | None, std: Any = None) -> Realisation:
        """The step's realisation from the environment's standard normals.

        :param eps_z: ``(n, 2)`` standard normals of the noise.
        :param eps_h: ``(n, 2)`` standard normals of the gain (None for a channel without fading).
        :param std: σ_z/√2, a number or one per row (default: this channel's).
        """
        sd = self.noise_std_per_axis if std is None else std
        h = None
        if self.fading is not None:
            if eps_h is None:
                raise ValueError(f"the {self.name} channel needs the gain's normals")
            h = complex_normal(eps_h)
        return Realisation(z=complex_normal(eps_z, sd), h=h)

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """m̂ from the transmitted ``m`` and the step's realisation (the one channel function).

        :param m: numpy complex ``(n,)`` symbols, or a torch ``(..., 2)`` tensor with ``xp=torch``;
            projected onto the unit disk.
        :param realisation: a :class:`Realisation` (on AWGN the noise ``z`` alone is accepted too).
        :param xp: ``numpy`` or ``torch``.
        """
        raise NotImplementedError

    def receiver_info(self, realisation: Realisation) -> dict[str, Any]:
        """What the scout is told besides m̂ at this step: ``{"h": h}`` with CSI, else ``{}``.

        :param realisation: the step's realisation.
        """
        return {"h": realisation.h} if self.csi and realisation.h is not None else {}

    def require_coherent(self, scheme: str) -> None:
        """Refuse, in one line, a coherent heuristic receiver on a fading channel without receiver CSI.

        :param scheme: the scheme asking (for the message).
        :raises ValueError: fading without CSI.
        """
        if self.bits:
            raise ValueError(
                f"{scheme} sends complex symbols: the {self.describe()} channel sends bits "
                "(its quantized scheme is hc-bits)"
            )
        if not self.coherent:
            raise ValueError(
                f"{scheme} assumes m̂ = h·P(m) + z (h = 1, or the gain the scout is told): the "
                f"{self.describe()} channel is not of that form"
            )
        if self.fading is not None and not self.csi:
            raise ValueError(
                f"{scheme} needs the fading gain at the scout: the {self.describe()} channel gives none "
                "(use csi=True / drop --no-csi)"
            )

    def require_awgn(self, scheme: str, why: str) -> None:
        """Refuse, in one line, a scheme that is written for the AWGN channel only.

        :param scheme: the scheme. :param why: the reason, for the message.
        :raises ValueError: any other channel.
        """
        if self.name != "awgn":
            raise ValueError(f"{scheme} runs on the AWGN channel only ({why}); got {self.describe()}")

    def coherent_gain(self, h: np.ndarray | None, scheme: str) -> np.ndarray | None:
        """What a coherent heuristic receiver (HC's equalise-and-estimate) needs: None on a channel
        without fading (every use has the nominal precision), else ``h`` itself (the scout divides m̂ by h
        and weighs the estimate by ``|h|²``).

        :param h: the scout's observed gains (``ScoutObservation.h``), or None.
        :param scheme: the scheme asking (for the refusal's message).
        :raises ValueError: one line, where the receiver is not told h (no CSI).
        """
        self.require_coherent(scheme)
        if self.fading is None:
            return None
        if h is None:
            raise ValueError(f"{scheme}: the scout's observation carries no fading gain h")
        return np.asarray(h)

    def describe(self) -> str:
        """A short human-readable name, e.g. ``"rayleigh (fast, CSI)"``."""
        return self.name


#: The registered channels by name, in registration order (:func:`register_channel`).
CHANNELS: dict[str, type[Channel]] = {}
_C = TypeVar("_C", bound=type[Channel])


def register_channel(cls: _C) -> _C:
    """Make a channel class nameable by configs (``GuideScoutConfig(channel=cls.name)``), the command line
    (``--channel``), the figures and the learners: a class decorator that fills :data:`CHANNELS`.

    :param cls: a :class:`Channel` subclass with its class attributes (:class:`Channel`'s docstring).
    :raises ValueError: one line, for a name already registered or a parameter that is no config field.
    """
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_" for c in name):
        raise ValueError(f"a channel's name must be a word of letters, digits, - or _, got {name!r}")
    if name in CHANNELS:
        raise ValueError(f"channel {name!r} is registered already ({CHANNELS[name].__qualname__})")
    unknown = [p for p in cls.parameters if p not in PARAMETER_FIELDS]
    if unknown:
        raise ValueError(
            f"channel {name!r}: {', '.join(unknown)} is no config field (the channels' parameters are "
            f"{', '.join(PARAMETER_FIELDS)})"
        )
    CHANNELS[name] = cls
    return cls


def channel_names() -> tuple[str, ...]:
    """The registered channels' names, in registration order (``awgn``, ``rayleigh``, ``bsc``, ``bec``, …)."""
    return tuple(CHANNELS)


def channel_class(name: str) -> type[Channel]:
    """The registered channel class of a name.

    :param name: a channel's name. :raises ValueError: one line, listing the registered names.
    """
    try:
        return CHANNELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown channel {name!r}; choose one of {', '.join(CHANNELS)}") from None


def equalise(mhat: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A coherent receiver's zero-forcing step: ``(m̂/h, |h|²)``. ``m̂/h = P(m) + z/h``, whose noise has
    ``|h|²`` times less precision than z's, so an estimator of AWGN weighs this use by ``|h|²``.

    :param mhat: received symbols ``(n,)``. :param h: the gains the receiver was told ``(n,)``.
    """
    gain2 = h.real * h.real + h.imag * h.imag
    # A gain of exactly 0 (probability 0) carries nothing: its estimate gets weight 0, not NaN.
    safe = np.where(gain2 > 0.0, h, 1.0)
    return mhat / safe, gain2


def _pairs_mul(h: Any, x: Any, xp: Any) -> Any:
    """Complex product of ``(..., 2)`` (Re, Im) tensors."""
    re = h[..., 0:1] * x[..., 0:1] - h[..., 1:2] * x[..., 1:2]
    im = h[..., 0:1] * x[..., 1:2] + h[..., 1:2] * x[..., 0:1]
    return xp.cat([re, im], dim=-1)


@register_channel
@dataclass(frozen=True)
class AWGNChannel(Channel):
    """Complex AWGN channel ``m̂ = P(m) + z`` with ``z ~ CN(0, σ_z²)`` (paper Sec. III); Sionna's ``AWGN``.

    :param snr_db: SNR = 10·log10(1/σ_z²) in dB, within [-60, 60].
    """

    name: ClassVar[str] = "awgn"
    coherent: ClassVar[bool] = True
    snr_db: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "snr_db", validate_snr_db(self.snr_db))

    def tag(self) -> str:
        """``""``: the AWGN figures are ``fig1.*`` / ``fig2.*``, as always (its zoo name is ``awgn``)."""
        return ""

    @property
    def noise_var(self) -> float:
        """σ_z², the total (complex) noise variance."""
        return 10.0 ** (-self.snr_db / 10.0)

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

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """``m̂ = P(m) + z`` (numpy: complex; torch: ``(..., 2)`` tensors).

        :param m: transmitted symbols (any modulus; projected onto the unit disk).
        :param realisation: the step's :class:`Realisation`, or its noise ``z`` itself.
        :param xp: ``numpy`` or ``torch``.
        """
        z = realisation.z if isinstance(realisation, Realisation) else realisation
        return project_unit_disk(m, xp) + z

    def apply_torch(self, m: torch.Tensor, eps: torch.Tensor | None = None) -> torch.Tensor:
        """torch face: differentiable ``m̂ = P(m) + (σ_z/√2)·ε`` (reparameterised noise).

        :param m: real tensor ``(..., 2)`` holding (Re m, Im m).
        :param eps: standard normal tensor of the same shape; drawn with ``torch.randn_like`` if None.
        """
        import torch

        if eps is None:
            eps = torch.randn_like(m)
        return self.apply(m, Realisation(z=self.noise_std_per_axis * eps), xp=torch)


@register_channel
@dataclass(frozen=True)
class RayleighChannel(Channel):
    """Flat Rayleigh fading ``m̂ = h·P(m) + z``, ``h ~ CN(0, 1)``, ``z ~ CN(0, σ_z²)`` (Sionna's
    ``RayleighBlockFading`` with one tap, followed by ``AWGN``). ``snr_db`` is the average SNR
    ``E|h|²/σ_z²`` = 1/σ_z².

    :param snr_db: average SNR in dB, within [-60, 60].
    :param fading: ``"fast"``: a new h every step; ``"block"``: one h for the whole episode.
    :param csi: the scout observes h (receiver CSI); the guide never does.
    """

    name: ClassVar[str] = "rayleigh"
    parameters: ClassVar[tuple[str, ...]] = ("fading", "csi")
    axis_label: ClassVar[str] = "average SNR E|h|²/σ_z² (dB)"
    coherent: ClassVar[bool] = True
    snr_db: float = 0.0
    fading: Fading = "fast"
    csi: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "snr_db", validate_snr_db(self.snr_db))
        if self.fading not in FADING_KINDS:
            raise ValueError(f"fading must be one of {', '.join(FADING_KINDS)}, got {self.fading!r}")
        if not isinstance(self.csi, bool):
            raise ValueError(f"csi must be a bool, got {self.csi!r}")

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """``m̂ = h·P(m) + z`` (numpy: complex; torch: ``(..., 2)`` tensors).

        :param m: transmitted symbols. :param realisation: the step's ``(h, z)``. :param xp: numpy or torch.
        """
        if not isinstance(realisation, Realisation) or realisation.h is None:
            raise ValueError("the rayleigh channel's realisation is (h, z): give a Realisation with h")
        x = project_unit_disk(m, xp)
        if xp is np:
            return realisation.h * x + realisation.z
        return _pairs_mul(realisation.h, x, xp) + realisation.z

    def describe(self) -> str:
        return f"rayleigh ({self.fading}, {'CSI' if self.csi else 'no CSI'})"

    def tag(self) -> str:
        """``rayleigh-<fading>-<csi|nocsi>``."""
        return f"{self.name}-{self.fading}-{'csi' if self.csi else 'nocsi'}"

    @classmethod
    def fields_from_tag(cls, rest: str) -> dict[str, Any]:
        fading, _, csi = rest.partition("-")
        if fading not in FADING_KINDS or csi not in ("csi", "nocsi"):
            raise cls.tag_error(rest)
        return {"fading": fading, "csi": csi == "csi"}

    @classmethod
    def tag_pattern(cls) -> str:
        return f"{cls.name}-<{'|'.join(FADING_KINDS)}>-<csi|nocsi>"


@dataclass(frozen=True)
class _Binary(Channel):
    """``bits`` binary channel uses a step (the base of the BSC and the BEC): the signs of the message's
    ``bits`` reals are sent, ``x = +1`` where ``m ≥ 0`` and ``−1`` elsewhere.

    :param bits: channel uses a step, 1 … :data:`BITS_MAX`.
    :param pb: the flip (BSC) or erasure (BEC) probability, within [0, 1].
    """

    name: ClassVar[str] = "binary"
    parameters: ClassVar[tuple[str, ...]] = ("bits", "pb")
    sends_bits: ClassVar[bool] = True
    axis_label: ClassVar[str] = "probability pb"
    bits: int = 8
    pb: float = 0.1
    snr_db: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.bits, bool) or not isinstance(self.bits, int | np.integer):
            raise ValueError(f"bits must be an integer within [1, {BITS_MAX}], got {self.bits!r}")
        if not 1 <= int(self.bits) <= BITS_MAX:
            raise ValueError(f"bits must be an integer within [1, {BITS_MAX}], got {self.bits!r}")
        object.__setattr__(self, "bits", int(self.bits))
        object.__setattr__(self, "pb", validate_probability(self.pb))

    @property
    def noise_var(self) -> float:
        raise ValueError(f"the {self.describe()} channel has no noise variance (it sends bits)")

    def realisation(self, eps_z: np.ndarray, eps_h: np.ndarray | None, std: Any = None) -> Realisation:
        """The mask ``ε < Φ⁻¹(pb)`` of the step's ``(n, bits)`` standard normals (each use with
        probability ``pb``). :param eps_z: ``(n, bits)`` normals. :param eps_h: unused. :param std: unused."""
        return Realisation(z=None, mask=np.asarray(eps_z) < _normal_quantile(self.pb))

    def signs(self, m: Any, xp: Any = np) -> Any:
        """``x = +1`` where ``m ≥ 0``, else ``−1``; with ``xp=torch`` a straight-through estimate (the sign
        forward, the identity's gradient backward), so a learner's gradient can reach the transmitter.

        :param m: ``(n, bits)`` reals. :param xp: numpy or torch.
        """
        if xp is np:
            return np.where(np.asarray(m, dtype=np.float64) >= 0.0, 1.0, -1.0)
        hard = xp.where(m >= 0, xp.ones_like(m), -xp.ones_like(m))
        return m + (hard - m).detach()

    def describe(self) -> str:
        return f"{self.name} ({self.bits} bits, pb={self.pb:g})"

    def title(self) -> str:
        return f"{self.name} ({self.bits} bits)"

    def tag(self) -> str:
        """``<name>-<bits>`` (``pb``, like the SNR, is an operating point, not part of the tag)."""
        return f"{self.name}-{self.bits}"

    @classmethod
    def fields_from_tag(cls, rest: str) -> dict[str, Any]:
        if not rest.isdigit():
            raise cls.tag_error(rest)
        return {"bits": int(rest)}

    @classmethod
    def tag_pattern(cls) -> str:
        return f"{cls.name}-<bits>"


@register_channel
@dataclass(frozen=True)
class BinarySymmetricChannel(_Binary):
    """The binary symmetric channel (Sionna's ``BinarySymmetricChannel``, bipolar): each of the ``bits`` uses
    is flipped with probability ``pb``, ``m̂ = x·(1 − 2f)``.

    :param bits: channel uses a step. :param pb: the crossover probability.
    """

    name: ClassVar[str] = "bsc"
    axis_label: ClassVar[str] = "crossover probability pb"
    bit_errors: ClassVar[str | None] = "flip"

    @property
    def realisation_key(self) -> str:
        return "flips"

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """``m̂ = x·(1 − 2f)``: the signs, the flipped ones negated (numpy or torch ``(n, bits)``)."""
        f = realisation.mask if isinstance(realisation, Realisation) else realisation
        x = self.signs(m, xp)
        if xp is np:
            return np.where(f, -x, x)
        return x * (1.0 - 2.0 * f.to(x.dtype))

    def soft_apply(self, soft_x: Any, e: Any) -> Any:
        """``x̃·(1 − 2ẽ)``: the relaxed flip."""
        return soft_x * (1.0 - 2.0 * e)


@register_channel
@dataclass(frozen=True)
class BinaryErasureChannel(_Binary):
    """The binary erasure channel (Sionna's ``BinaryErasureChannel``, bipolar): each of the ``bits`` uses is
    erased with probability ``pb``, ``m̂ = x·(1 − e)`` (0: erased).

    :param bits: channel uses a step. :param pb: the erasure probability.
    """

    name: ClassVar[str] = "bec"
    axis_label: ClassVar[str] = "erasure probability pb"
    bit_errors: ClassVar[str | None] = "erasure"

    @property
    def realisation_key(self) -> str:
        return "erasures"

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """``m̂ = x·(1 − e)``: the signs, the erased ones 0 (numpy or torch ``(n, bits)``)."""
        e = realisation.mask if isinstance(realisation, Realisation) else realisation
        x = self.signs(m, xp)
        if xp is np:
            return np.where(e, 0.0, x)
        return x * (1.0 - e.to(x.dtype))

    def soft_apply(self, soft_x: Any, e: Any) -> Any:
        """``x̃·(1 − ẽ)``: the relaxed erasure."""
        return soft_x * (1.0 - e)


@register_channel
@dataclass(frozen=True)
class ZChannel(_Binary):
    """The Z channel (bipolar): each of the ``bits`` uses whose sign is +1 is flipped to −1 with
    probability ``pb``, a −1 is never flipped: ``m̂ = x − f·(1 + x)``. The realisation is the flip mask
    ``f`` of every use (each with probability ``pb``); it acts on the +1 uses only. HC (Bits) has no
    receiver for it (its errors are neither symmetric flips nor erasures: ``bit_errors`` None).

    :param bits: channel uses a step. :param pb: the probability that a +1 is received as −1.
    """

    name: ClassVar[str] = "zc"
    axis_label: ClassVar[str] = "flip probability pb (+1 → −1)"

    @property
    def realisation_key(self) -> str:
        return "flips"

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        """``m̂ = x − f·(1 + x)``: the signs, the flipped +1 received as −1 (numpy or torch ``(n, bits)``)."""
        f = realisation.mask if isinstance(realisation, Realisation) else realisation
        x = self.signs(m, xp)
        if xp is np:
            return np.where(f, -1.0, x)
        return x - f.to(x.dtype) * (1.0 + x)

    def soft_apply(self, soft_x: Any, e: Any) -> Any:
        """``x̃ − ẽ·(1 + x̃)``: the relaxed flip of a +1."""
        return soft_x - e * (1.0 + soft_x)


def validate_probability(pb: Any) -> float:
    """``pb`` as a float within [0, 1], or a one-line ``ValueError``. :param pb: a probability."""
    try:
        value = float(pb)
    except (TypeError, ValueError):
        raise ValueError(f"pb must be a probability within [0, 1], got {pb!r}") from None
    if isinstance(pb, bool) or not 0.0 <= value <= 1.0:  # NaN fails the comparison too
        raise ValueError(f"pb must be a probability within [0, 1], got {pb!r}")
    return value


def _normal_quantile(p: float) -> float:
    """Φ⁻¹(p), with Φ⁻¹(0) = −∞ and Φ⁻¹(1) = +∞ (a mask then never / always set)."""
    if p <= 0.0:
        return -math.inf
    if p >= 1.0:
        return math.inf
    from statistics import NormalDist

    return NormalDist().inv_cdf(p)


def make_channel(config: Any, snr_db: float | None = None) -> Channel:
    """The channel a :class:`~effcomm.envs.config.GuideScoutConfig` names, built by its registered class
    (:meth:`Channel.from_config`).

    :param config: the game's parameters (``channel``, ``snr_db`` and the channel's parameters).
    :param snr_db: the SNR to use instead of the config's (e.g. a row's SNR drawn from ``snr_db_range``).
    :raises ValueError: one line, for a name that is not registered.
    """
    snr = config.snr_db if snr_db is None else snr_db
    return channel_class(getattr(config, "channel", "awgn")).from_config(config, snr)
