"""Parameters of the guide–scout MA-POMDP (paper Sec. III and Sec. V), validated in one place."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

from effcomm.channel import (
    BITS_MAX,
    CHANNELS,
    FADING_KINDS,
    PARAMETER_FIELDS,
    ChannelName,
    Fading,
    channel_class,
    channel_names,
    noise_variance,
    validate_probability,
    validate_snr_db,
)

RewardDistance = Literal["after", "before"]


class _ChannelParameters(Mapping[str, tuple[str, ...]]):
    """name → :attr:`~effcomm.channel.Channel.parameters` of every registered channel, read from the
    registry at each look-up."""

    def __getitem__(self, name: str) -> tuple[str, ...]:
        return channel_class(name).parameters

    def __iter__(self) -> Iterator[str]:
        return iter(channel_names())

    def __len__(self) -> int:
        return len(CHANNELS)


#: Each registered channel's own parameters (:attr:`effcomm.channel.Channel.parameters`), a read-only view of
#: the registry :data:`effcomm.channel.CHANNELS` (a channel registered later is in it too): a config whose
#: channel does not use a parameter keeps it at its default, and :meth:`GuideScoutConfig.to_dict` leaves
#: out what the channel does not use (so an AWGN config's dictionary is what it always was).
CHANNEL_PARAMETERS: Mapping[str, tuple[str, ...]] = _ChannelParameters()
#: The config fields that name the channel and its parameters (left out of an AWGN config's dictionary).
CHANNEL_FIELDS = ("channel", *PARAMETER_FIELDS)


@dataclass(frozen=True)
class GuideScoutConfig:
    """World, agent and channel parameters with the paper's defaults (Sec. V).

    The treasure lies on the integer grid ``{0..height} × {0..width}`` (``[G] = {0, …, G}``,
    Sec. III), the world is the continuous square ``[0, height] × [0, width]``, and the scout starts
    at ``(height/2, width/2)``. The scout's position is clipped to the world after every move.

    :param height: H, world size along x (grid has H+1 points).
    :param width: W, world size along y (grid has W+1 points).
    :param k: maximum step of the scout per axis, ``A_2 = [-k, k]²``; the context bit is
        ``ξ = 1{‖g − p‖∞ ≤ k/2}``.
    :param steps_max: episode length limit (truncation), i.e. the number of channel uses.
    :param snr_db: SNR = 10·log10(1/σ_z²) in dB.
    :param reward_distance: which position ``u`` of Eq. (11) is measured from: ``"after"`` (default)
        uses ``u = g − p⁽ᵗ⁾`` after this step's move, so the shaping reward responds to this step's
        action; ``"before"`` uses ``u = g − p⁽ᵗ⁻¹⁾`` as in Algorithm 1's notation.
    :param context: whether the scout observes ξ (False is the paper's no-context ablation; ξ is then
        reported as 0).
    :param snr_db_range: ``(lo, hi)`` in dB: each episode draws its own SNR uniformly from ``[lo, hi)``
        (deterministically per episode, from its own stream, :mod:`effcomm.envs.streams`), and ``snr_db``
        is not used. ``None`` (default): every episode has ``snr_db``.
    :param observe_snr: both agents observe the episode's SNR (a system parameter both ends may know; the
        scout still never sees g or z): the Gymnasium faces add ``obs["snr_db"]``, and with a range the
        batched game's observations carry each row's SNR (``GuideObservation.snr_db``).
    :param channel: the channel, one of :func:`~effcomm.channel.channel_names` (:mod:`effcomm.channel`,
        docs/channels.md): ``"awgn"`` (the paper's, the default), ``"rayleigh"`` (flat Rayleigh fading;
        ``snr_db`` is then the average SNR), ``"bsc"`` or ``"bec"`` (binary channels, no SNR), or a
        channel registered with :func:`~effcomm.channel.register_channel`.
    :param fading: Rayleigh only: ``"fast"`` (a new gain every step) or ``"block"`` (one per episode).
    :param csi: Rayleigh only: the scout observes the gain h (receiver CSI); ``False``: it does not.
    :param bits: the binary channels only (``"bsc"``, ``"bec"``): channel uses a step (the guide sends the
        signs of ``bits`` reals), 1 … 64.
    :param pb: the binary channels only: the crossover (BSC) or erasure (BEC) probability, within [0, 1].
    """

    height: int = field(default=512, metadata={"help": "world height H (grid 0..H)"})
    width: int = field(default=512, metadata={"help": "world width W (grid 0..W)"})
    k: float = field(default=32.0, metadata={"help": "maximum scout step per axis"})
    steps_max: int = field(default=45, metadata={"help": "episode length limit (channel uses)"})
    snr_db: float = field(default=0.0, metadata={"help": "SNR = 10 log10(1/σ_z²) in dB"})
    reward_distance: RewardDistance = field(
        default="after", metadata={"help": "Eq. (11)'s u measured after or before the move"}
    )
    context: bool = field(
        default=True, metadata={"help": "the scout observes ξ (--no-context: the ablation)"}
    )
    snr_db_range: tuple[float, float] | None = field(
        default=None,
        metadata={
            "help": "per-episode SNR drawn uniformly from [LO, HI) dB (replaces --snr-db)",
            "argparse": {"nargs": 2, "type": float, "metavar": ("LO", "HI")},
        },
    )
    observe_snr: bool = field(
        default=False, metadata={"help": "both agents observe the episode's SNR (obs['snr_db'])"}
    )
    channel: ChannelName = field(
        default="awgn",
        metadata={
            "help": "the channel: awgn (the paper's), rayleigh (flat fading), bsc or bec (bits), or another "
            "registered one",
            "choices": channel_names,
        },
    )
    fading: Fading = field(
        default="fast", metadata={"help": "rayleigh: a new gain every step (fast) or one per episode (block)"}
    )
    csi: bool = field(default=True, metadata={"help": "rayleigh: the scout observes the fading gain h"})
    bits: int = field(default=8, metadata={"help": "bsc/bec: binary channel uses (bits) a step"})
    pb: float = field(default=0.1, metadata={"help": "bsc/bec: the crossover / erasure probability"})

    def __post_init__(self) -> None:
        for name in ("height", "width", "steps_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not (isinstance(self.k, int | float) and math.isfinite(self.k) and self.k > 0):
            raise ValueError(f"k must be a finite number > 0, got {self.k!r}")
        object.__setattr__(self, "k", float(self.k))
        object.__setattr__(self, "snr_db", validate_snr_db(self.snr_db))
        if self.reward_distance not in ("after", "before"):
            raise ValueError(f"reward_distance must be 'after' or 'before', got {self.reward_distance!r}")
        if not isinstance(self.context, bool):
            raise ValueError(f"context must be a bool, got {self.context!r}")
        object.__setattr__(self, "snr_db_range", _validate_range(self.snr_db_range))
        if not isinstance(self.observe_snr, bool):
            raise ValueError(f"observe_snr must be a bool, got {self.observe_snr!r}")
        self._check_channel()

    def _check_channel(self) -> None:
        """The channel's name and parameters, each validated (one-line ``ValueError``); a parameter the
        channel does not use must stay at its default (so a flag given for another channel is refused)."""
        if not isinstance(self.channel, str) or self.channel not in CHANNELS:
            raise ValueError(f"channel must be one of {', '.join(channel_names())}, got {self.channel!r}")
        if self.fading not in FADING_KINDS:
            raise ValueError(f"fading must be one of {', '.join(FADING_KINDS)}, got {self.fading!r}")
        if not isinstance(self.csi, bool):
            raise ValueError(f"csi must be a bool, got {self.csi!r}")
        if isinstance(self.bits, bool) or not isinstance(self.bits, int) or not 1 <= self.bits <= BITS_MAX:
            raise ValueError(f"bits must be an integer within [1, {BITS_MAX}], got {self.bits!r}")
        object.__setattr__(self, "pb", validate_probability(self.pb))
        kind = CHANNELS[self.channel]
        defaults = {f.name: f.default for f in fields(self)}
        for name in CHANNEL_FIELDS[1:]:
            if name not in kind.parameters and getattr(self, name) != defaults[name]:
                raise ValueError(f"{name} is a parameter of another channel, not of channel={self.channel}")
        if kind.sends_bits:
            # snr_db is left as it is and not used (an env id's SNR does not stand in the way).
            given = (("snr_db_range", self.snr_db_range is not None), ("observe_snr", self.observe_snr))
            for name, set_ in given:
                if set_:
                    raise ValueError(f"channel={self.channel} sends bits: it has no SNR ({name} is not used)")

    @property
    def noise_var(self) -> float:
        """σ_z² of the fixed SNR.

        :raises ValueError: with ``snr_db_range`` σ_z² differs per episode (read the episode's SNR from
            the observation); a scheme that assumes one SNR refuses such a config instead of using
            ``snr_db`` silently.
        """
        if self.snr_db_range is not None:
            raise ValueError(
                f"the SNR is drawn per episode from {list(self.snr_db_range)} dB (snr_db_range); "
                "this scheme needs a fixed --snr-db"
            )
        return noise_variance(self.snr_db)

    @property
    def max_noise_var(self) -> float:
        """σ_z² of the noisiest episode: the fixed SNR's, or with ``snr_db_range`` its lowest SNR's (e.g. the
        extent of a drawing of received symbols)."""
        return noise_variance(self.snr_db if self.snr_db_range is None else self.snr_db_range[0])

    @property
    def start(self) -> tuple[float, float]:
        """p⁽⁰⁾ = (H/2, W/2)."""
        return (self.height / 2.0, self.width / 2.0)

    def replace(self, **changes: Any) -> GuideScoutConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dictionary; the channel's fields only where they matter: nothing for AWGN (the
        dictionary of every config made before channels were named), the channel's name and its own
        parameters otherwise. ``GuideScoutConfig(**config.to_dict()) == config`` always holds."""
        d = asdict(self)
        used = CHANNEL_PARAMETERS[self.channel]
        for name in CHANNEL_FIELDS:
            if self.channel == "awgn" or (name != "channel" and name not in used):
                del d[name]
        return d


def config_columns(d: dict[str, Any]) -> dict[str, Any]:
    """Every field of a config's dictionary (:meth:`GuideScoutConfig.to_dict`, which leaves out the channel's
    unused fields), the missing ones at their defaults: the columns of a table of results.

    :param d: a config's dictionary (or a subset of its fields).
    """
    return {**asdict(GuideScoutConfig()), **d}


def _validate_range(value: Any) -> tuple[float, float] | None:
    """``snr_db_range`` as ``(lo, hi)`` floats within the channel's SNRs with ``lo <= hi``, or None.

    :param value: None or a pair of numbers (a list from YAML or the command line is accepted).
    :raises ValueError: one line, for anything else.
    """
    if value is None:
        return None
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"snr_db_range must be a pair (lo, hi) of dB values, got {value!r}")
    try:
        lo, hi = (validate_snr_db(v) for v in value)
    except ValueError as exc:
        raise ValueError(f"snr_db_range {list(value)!r}: {exc}") from None
    if not lo <= hi:
        raise ValueError(f"snr_db_range needs lo <= hi, got {list(value)!r}")
    return (lo, hi)
