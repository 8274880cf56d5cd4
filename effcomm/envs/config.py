"""Parameters of the guide–scout MA-POMDP (paper Sec. III and Sec. V), validated in one place."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

from effcomm.channel import noise_variance, validate_snr_db

RewardDistance = Literal["after", "before"]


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
        return asdict(self)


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
