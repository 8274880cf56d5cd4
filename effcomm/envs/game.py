"""The guide–scout game, vectorized over episodes, with a decentralized stepping API.

One step ``t`` of the MA-POMDP (paper Sec. III) is four calls, in this order, and a fifth between steps::

    obs1 = game.guide_observation()          # o₁ = (p⁽ᵗ⁻¹⁾, g): the guide sees everything
    mhat = game.transmit(m)                  # the environment applies the channel: m̂ = P(m) + z
    obs2 = game.scout_observation()          # o₂ = (m̂⁽ᵗ⁾, p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾): never g
    result = game.move(a)                    # p⁽ᵗ⁾ = clip(p⁽ᵗ⁻¹⁾ + clip(a, -k, k), world)
    keep = game.drop_finished()              # finished episodes leave the working arrays (evaluator)
    # or: game.restart(rows, g)              # new episodes in place of finished ones (SB3 vector env)

This is the one implementation of the game: the evaluator, the Gymnasium env
(:mod:`effcomm.envs.guide_scout`) and the SB3 vector env (:mod:`effcomm.envs.vec_env`) are adapters over
it, and the step's rules (move, ξ, arrival, reward) are the functions of :mod:`effcomm.envs.rules`.

With ``config.snr_db_range`` every row has its own SNR (``snr_db``, given by the caller: :meth:`from_seed`
draws the episodes' SNRs from their stream), which scales that row's noise; with ``config.observe_snr``
both observations then carry the rows' SNRs (``snr_db``), a system parameter both agents may know. With a
fixed SNR nothing changes: one scalar σ_z/√2 for every row, as before.

The game owns the channel's realisation: it draws the standard normals from its streams (a
:class:`~effcomm.envs.streams.NoiseSource` for the noise and, for a fading channel, one for the gain),
the config's channel (:func:`effcomm.channel.make_channel`) turns them into the step's
:class:`~effcomm.channel.Realisation` and applies it (:meth:`~effcomm.channel.Channel.apply`), after the
game has enforced the power constraint by projecting every message onto the unit disk. The scout's
observation carries what the channel tells the receiver (the gain ``h`` with CSI). Termination is checked
after each move (``‖g − p⁽ᵗ⁾‖∞ ≤ 0.5``; an episode whose treasure is the start cell still needs one
step), truncation when a row has taken ``steps_max`` steps. Finished episodes are dropped, so they stop
costing work; their outcomes stay in :attr:`GuideScoutGame.outcomes`. Arrays are stored per axis (x and
y separately) for speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from effcomm.channel import Channel, Realisation, make_channel, project_unit_disk
from effcomm.channel import noise_std_per_axis as _noise_std_per_axis
from effcomm.envs import rules
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.rules import linf
from effcomm.envs.streams import NoiseSource, chunk_fading, chunk_snr_db, chunk_streams

__all__ = [
    "EpisodeOutcomes",
    "GuideObservation",
    "GuideScoutGame",
    "ScoutObservation",
    "StepResult",
    "linf",
    "noise_std_per_axis",
]


def noise_std_per_axis(snr_db: np.ndarray) -> np.ndarray:
    """σ_z/√2 = √(10^(−SNR/10)/2) per row, the standard deviation of Re z and Im z
    (:func:`effcomm.channel.noise_std_per_axis`, the one formula).

    :param snr_db: SNRs in dB ``(n,)``.
    """
    return np.asarray(_noise_std_per_axis(np.asarray(snr_db, dtype=np.float64)))


def _pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per-axis arrays ``(n,)`` as one ``(n, 2)`` array."""
    return np.stack([x, y], axis=1)


@dataclass
class GuideObservation:
    """o₁ for the running episodes: scout position (px, py) and treasure (gx, gy), each ``(n,)``; and, when
    the config draws the SNR per episode and the agents observe it, each row's SNR in dB ``snr_db``
    (otherwise None: the SNR is the config's ``snr_db``, known to every scheme through ``reset``)."""

    px: np.ndarray
    py: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    snr_db: np.ndarray | None = None

    @property
    def p(self) -> np.ndarray:
        """Scout positions ``(n, 2)``."""
        return _pairs(self.px, self.py)

    @property
    def g(self) -> np.ndarray:
        """Treasures ``(n, 2)``."""
        return _pairs(self.gx, self.gy)


@dataclass
class ScoutObservation:
    """o₂ for the running episodes: received symbol ``mhat`` ``(n,)`` complex, own position (px, py),
    and context bit ``xi`` ``(n,)`` bool; ``snr_db`` as in :class:`GuideObservation`; ``h`` ``(n,)``
    complex, this step's fading gain, only where the channel tells the receiver (Rayleigh with CSI;
    otherwise None). There is deliberately no treasure (and no noise) field."""

    mhat: np.ndarray
    px: np.ndarray
    py: np.ndarray
    xi: np.ndarray
    snr_db: np.ndarray | None = None
    h: np.ndarray | None = None

    @property
    def p(self) -> np.ndarray:
        """Scout positions ``(n, 2)``."""
        return _pairs(self.px, self.py)


@dataclass
class StepResult:
    """Per running episode (before dropping): reward (Eqs. 9–11, or None if not computed),
    terminated (arrived) and truncated (``t = steps_max`` without arriving)."""

    reward: np.ndarray | None
    terminated: np.ndarray
    truncated: np.ndarray

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


@dataclass
class EpisodeOutcomes:
    """Per-episode outcomes: steps taken, arrival, Σ|m|² and max |m|² over the episode."""

    steps: np.ndarray
    arrived: np.ndarray
    power_sum: np.ndarray
    power_max: np.ndarray

    @classmethod
    def empty(cls, n: int) -> EpisodeOutcomes:
        return cls(
            steps=np.zeros(n, dtype=np.int64),
            arrived=np.zeros(n, dtype=bool),
            power_sum=np.zeros(n),
            power_max=np.zeros(n),
        )


class GuideScoutGame:
    """A batch of guide–scout episodes stepped together (decentralized API).

    :param config: world/channel parameters.
    :param g: integer treasure positions ``(n, 2)``.
    :param noise: the source of the channel's standard normals.
    :param compute_reward: compute Eqs. (9)–(11) in :meth:`move` (evaluations switch it off).
    :param snr_db: each row's SNR in dB ``(n,)``; required when ``config.snr_db_range`` is set, refused
        otherwise (the config's ``snr_db`` is every row's).
    :param fading: the source of the fading gain's standard normals (drawn like the noise, for the same
        rows); required by a fading channel, refused otherwise.
    """

    def __init__(
        self,
        config: GuideScoutConfig,
        g: np.ndarray,
        noise: NoiseSource,
        compute_reward: bool = True,
        snr_db: np.ndarray | None = None,
        fading: NoiseSource | None = None,
    ) -> None:
        g = np.asarray(g)
        if g.ndim != 2 or g.shape[1] != 2:
            raise ValueError(f"g must have shape (n, 2), got {g.shape}")
        n = g.shape[0]
        self.config = config
        self._channel = make_channel(config)
        if (fading is None) != (self._channel.fading is None):
            need = "needs" if fading is None else "has no use for"
            raise ValueError(f"the {self._channel.describe()} channel {need} a source of fading normals")
        self.fading = fading
        #: Each row's SNR (dB) when the config draws it per episode, else None.
        self.snr_db: np.ndarray | None = self._check_snr(snr_db, n)
        #: σ_z/√2: one float (fixed SNR) or one per row (``snr_db_range``).
        self.noise_std: float | np.ndarray = (
            self._channel.noise_std_per_axis if self.snr_db is None else noise_std_per_axis(self.snr_db)
        )
        self.noise = noise
        self.compute_reward = compute_reward
        self.outcomes = EpisodeOutcomes.empty(n)
        self.t = 0  # calls of move() since the game was made
        # Working arrays for the running episodes only.
        self.ids = np.arange(n)
        self.gx = g[:, 0].astype(np.float64)
        self.gy = g[:, 1].astype(np.float64)
        self.px = np.full(n, config.start[0])
        self.py = np.full(n, config.start[1])
        self.steps = np.zeros(n, dtype=np.int64)  # steps taken in each row's current episode
        self._oldest = 0  # an upper bound of self.steps (no row can time out before it reaches steps_max)
        self.xi = self._context(linf(self.gx - self.px, self.gy - self.py))
        bits = self._channel.bits
        self.mhat = np.zeros((n, bits)) if bits else np.zeros(n, dtype=np.complex128)
        self.last_eps = np.zeros((n, self._channel.normals_per_step))
        #: The last step's sent symbols P(m) (a binary channel's signs) and realisation (rendering, tests).
        self.last_sent = np.zeros_like(self.mhat)
        self.last_realisation: Realisation | None = None
        #: The last step's gains the scout was told (CSI), else None.
        self.h: np.ndarray | None = None
        self._power_sum = np.zeros(n)
        self._power_max = np.zeros(n)
        self._done = np.zeros(n, dtype=bool)
        self._terminated = np.zeros(n, dtype=bool)
        self._finished = np.zeros(n, dtype=bool)  # rows whose outcome is recorded but not yet dropped
        self._n_finished = 0
        self._turn = 0  # 0: guide's turn, 1: scout's turn

    def _check_snr(self, snr_db: np.ndarray | None, n: int) -> np.ndarray | None:
        """The rows' SNRs as a float64 ``(n,)`` array (None for a fixed-SNR config); see ``__init__``."""
        if self.config.snr_db_range is None:
            if snr_db is not None:
                raise ValueError("per-row SNRs need a config with snr_db_range (a fixed SNR is the config's)")
            return None
        if snr_db is None:
            raise ValueError("this config draws the SNR per episode (snr_db_range): give each row's snr_db")
        out = np.array(snr_db, dtype=np.float64).reshape(-1)
        if out.shape != (n,):
            raise ValueError(f"snr_db must have shape ({n},), got {np.shape(snr_db)}")
        return out

    @property
    def channel(self) -> Channel:
        """The channel every row shares: the config's, or with ``snr_db_range`` the rows' common SNR (a
        one-episode game, e.g. the Gymnasium face).

        :raises ValueError: rows with different SNRs (use :attr:`snr_db` / :attr:`noise_std`).
        """
        if self.snr_db is None:
            return self._channel
        if self.snr_db.size and np.all(self.snr_db == self.snr_db[0]):
            return make_channel(self.config, float(self.snr_db[0]))
        raise ValueError("the rows have their own SNRs (snr_db_range): use game.snr_db / game.noise_std")

    def _observed_snr(self) -> np.ndarray | None:
        return self.snr_db if self.config.observe_snr else None

    @classmethod
    def from_seed(
        cls, config: GuideScoutConfig, seed: int, start: int, stop: int, compute_reward: bool = True
    ) -> GuideScoutGame:
        """Episodes ``start … stop-1`` of ``seed`` (``start`` on a block boundary), as the evaluator has them
        (with ``snr_db_range``, each episode's SNR from its own stream,
        :func:`~effcomm.envs.streams.chunk_snr_db`).

        :param config: parameters.
        :param seed: run seed.
        :param start: first episode index (a multiple of :data:`~effcomm.envs.streams.BLOCK`).
        :param stop: one past the last episode index.
        :param compute_reward: see the class docstring.
        """
        width = make_channel(config).normals_per_step
        g, noise = chunk_streams(seed, start, stop, config.height, config.width, width)
        rng = config.snr_db_range
        snr = None if rng is None else chunk_snr_db(seed, start, stop, rng)
        kind = make_channel(config).fading
        fading = None if kind is None else chunk_fading(seed, start, stop, kind)
        return cls(config, g, noise, compute_reward=compute_reward, snr_db=snr, fading=fading)

    @property
    def n_running(self) -> int:
        """Rows in the working arrays (episodes still running, plus finished ones not yet dropped)."""
        return int(self.ids.shape[0])

    @property
    def live(self) -> np.ndarray:
        """Mask of the rows whose episode was still running before the last :meth:`move`."""
        return ~self._finished

    @property
    def just_finished(self) -> np.ndarray:
        """Mask of the rows whose episode ended in the last :meth:`move` (until :meth:`drop_finished`)."""
        return self._done & ~self._finished

    @property
    def n_live(self) -> int:
        """Episodes still running."""
        return self.n_running - self._n_finished

    @property
    def p(self) -> np.ndarray:
        """Positions of the running episodes ``(n, 2)``."""
        return _pairs(self.px, self.py)

    @property
    def g(self) -> np.ndarray:
        """Treasures of the running episodes ``(n, 2)``."""
        return _pairs(self.gx, self.gy)

    def _context(self, dist_inf: np.ndarray) -> np.ndarray:
        return rules.context_bit(dist_inf, self.config.k, self.config.context)

    def guide_observation(self) -> GuideObservation:
        """o₁⁽ᵗ⁾ = (p⁽ᵗ⁻¹⁾, g) for the running episodes (and their SNRs, see :class:`GuideObservation`)."""
        return GuideObservation(self.px, self.py, self.gx, self.gy, self._observed_snr())

    def transmit(self, m: np.ndarray) -> np.ndarray:
        """Apply the channel to the guide's messages and return m̂ (complex, one per running episode; a
        binary channel's ``(n_running, bits)`` reals in {−1, 0, +1}).

        Messages outside the unit disk are projected onto it (|m|² ≤ 1 always holds). A binary channel
        sends the signs of its ``(n_running, bits)`` reals; the power a step is then 1 (each use one
        unit-energy bit).

        :param m: complex messages ``(n_running,)``, or ``(n_running, bits)`` reals for a binary channel.
        """
        if self._turn != 0:
            raise RuntimeError("transmit() called twice without move()")
        m = np.asarray(m)
        bits = self._channel.bits
        shape = (self.n_running, bits) if bits else (self.n_running,)
        if m.shape != shape:
            raise ValueError(f"message must have shape {shape}, got {m.shape}")
        if bits:
            if np.isnan(m).any():
                raise ValueError("message contains NaN")
            power = np.ones(self.n_running)
        else:
            m = np.asarray(m, dtype=np.complex128)
            power = m.real * m.real + m.imag * m.imag
            if not power.max(initial=0.0) <= 1.0:  # also catches NaN
                if np.isnan(power).any():
                    raise ValueError("message contains NaN")
                m = project_unit_disk(m)
                power = m.real * m.real + m.imag * m.imag
        self._power_sum += power
        np.maximum(self._power_max, power, out=self._power_max)
        eps = self._draw(self.noise, self._channel.normals_per_step)
        eps_h = None if self.fading is None else self._draw(self.fading, 2)
        self.last_eps = eps
        # z = (σ_z/√2)·ε per axis (effcomm.channel); σ_z per row with snr_db_range.
        realisation = self._channel.realisation(eps, eps_h, self.noise_std)
        self.last_sent = self._channel.signs(m) if bits else m  # type: ignore[attr-defined]
        self.last_realisation = realisation
        self.mhat = self._channel.apply(m, realisation)
        self.h = self._channel.receiver_info(realisation).get("h")
        self._turn = 1
        return self.mhat

    def _draw(self, source: NoiseSource, width: int) -> np.ndarray:
        """This step's ``(n_running, width)`` standard normals from ``source``: finished rows awaiting a
        drop get zeros; the stream is drawn for live episodes only, so it does not depend on when rows are
        dropped."""
        if self._n_finished:
            live = np.flatnonzero(~self._finished)
            eps = np.zeros((self.n_running, width))
            eps[live] = source.draw(self.ids[live])
            return eps
        return source.draw(self.ids)

    def scout_observation(self) -> ScoutObservation:
        """o₂⁽ᵗ⁾ = (m̂⁽ᵗ⁾, p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾) for the running episodes; call after :meth:`transmit`."""
        if self._turn != 1:
            raise RuntimeError("scout_observation() needs transmit() first")
        return ScoutObservation(self.mhat, self.px, self.py, self.xi, self._observed_snr(), self.h)

    def move(self, a: np.ndarray | tuple[np.ndarray, np.ndarray]) -> StepResult:
        """Apply the scout's actions, clipped to ``[-k, k]²``; the position is clipped to the world.

        :param a: actions ``(n_running, 2)`` (or a tuple ``(a_x, a_y)`` of ``(n_running,)`` arrays).
        """
        if self._turn != 1:
            raise RuntimeError("move() needs transmit() first")
        if isinstance(a, tuple):
            ax, ay = (np.asarray(c, dtype=np.float64) for c in a)
        else:
            a = np.asarray(a, dtype=np.float64)
            if a.shape != (self.n_running, 2):
                raise ValueError(f"action must have shape ({self.n_running}, 2), got {a.shape}")
            ax, ay = a[:, 0], a[:, 1]
        if ax.shape != (self.n_running,) or ay.shape != (self.n_running,):
            raise ValueError(f"action must have {self.n_running} rows")
        if np.isnan(ax).any() or np.isnan(ay).any():
            raise ValueError("action contains NaN")
        c, k = self.config, self.config.k
        px_before, py_before = self.px, self.py
        px = self.px = rules.move(px_before, ax, k, c.height)
        py = self.py = rules.move(py_before, ay, k, c.width)
        self.t += 1
        self.steps += 1
        self._turn = 0
        ux = self.gx - px
        uy = self.gy - py
        dist_inf = linf(ux, uy)
        terminated = rules.arrived(dist_inf)
        self._oldest += 1
        if (
            self._oldest >= c.steps_max
        ):  # some row may have run out of time (always so for the evaluator's last step)
            out_of_time = self.steps >= c.steps_max
            truncated = out_of_time & ~terminated
            self._done = terminated | out_of_time
        else:
            truncated = np.zeros_like(terminated)
            self._done = terminated
        self._terminated = terminated
        reward = None
        if self.compute_reward:
            if c.reward_distance == "after":
                reward = rules.shaping_reward(ux, uy, c.steps_max, terminated)
            else:
                reward = rules.shaping_reward(
                    self.gx - px_before, self.gy - py_before, c.steps_max, terminated
                )
        self.xi = self._context(dist_inf)
        return StepResult(reward=reward, terminated=terminated, truncated=truncated)

    def restart(self, rows: np.ndarray, g: np.ndarray, snr_db: np.ndarray | None = None) -> None:
        """Start new episodes in place in ``rows`` (the SB3 vector env's auto-reset): treasure ``g``, the
        scout back at the start, step count, power and ξ reset. Outcomes are not recorded for restarted
        rows (call :meth:`drop_finished` first if they are wanted); the noise source is the caller's to
        restart (see :class:`~effcomm.envs.streams.EpisodeNoise`). Call between :meth:`move` and the next
        :meth:`transmit`.

        :param rows: indices of the working rows to restart.
        :param g: their new integer treasures ``(len(rows), 2)``.
        :param snr_db: their new episodes' SNRs ``(len(rows),)`` (with ``snr_db_range`` only).
        """
        if self._turn != 0:
            raise RuntimeError("restart() between transmit() and move()")
        g = np.asarray(g)
        snr = self._check_snr(snr_db, g.shape[0])
        if snr is not None:
            assert self.snr_db is not None and isinstance(self.noise_std, np.ndarray)
            self.snr_db[rows] = snr
            self.noise_std[rows] = noise_std_per_axis(snr)
        self.gx[rows] = g[:, 0]
        self.gy[rows] = g[:, 1]
        self.px[rows] = self.config.start[0]
        self.py[rows] = self.config.start[1]
        self.steps[rows] = 0
        self._oldest = int(self.steps.max(initial=0))
        self._power_sum[rows] = 0.0
        self._power_max[rows] = 0.0
        self._done[rows] = False
        self._terminated[rows] = False
        self.xi[rows] = self._context(linf(self.gx[rows] - self.px[rows], self.gy[rows] - self.py[rows]))

    def drop_finished(self, min_fraction: float = 0.0) -> np.ndarray | None:
        """Record the outcomes of episodes that ended in the last :meth:`move` and drop finished rows.

        Rows are dropped once at least ``min_fraction`` of the working rows have finished (0: at once;
        the evaluator batches drops, since copying every array each step costs more than carrying a
        few finished rows along). Returns the boolean ``keep`` mask over the previous rows when rows
        were dropped (a policy drops the same rows of its own state), else ``None``.

        :param min_fraction: fraction of finished rows that triggers the drop.
        """
        done = self._done & ~self._finished
        if done.any():
            ended = self.ids[done]
            out = self.outcomes
            out.steps[ended] = self.steps[done]
            out.arrived[ended] = self._terminated[done]
            out.power_sum[ended] = self._power_sum[done]
            out.power_max[ended] = self._power_max[done]
            self._finished |= done
            self._n_finished = int(np.count_nonzero(self._finished))
        n = self.n_running
        if self._n_finished == 0 or (self._n_finished < n and self._n_finished < min_fraction * n):
            return None
        keep = ~self._finished
        idx = np.flatnonzero(keep)
        for name in ("ids", "gx", "gy", "px", "py", "steps", "xi", "mhat", "_power_sum", "_power_max"):
            setattr(self, name, getattr(self, name).take(idx, axis=0))
        if self.h is not None:
            self.h = self.h.take(idx)
        if self.snr_db is not None:
            assert isinstance(self.noise_std, np.ndarray)
            self.snr_db = self.snr_db.take(idx)
            self.noise_std = self.noise_std.take(idx)
        self._finished = np.zeros(idx.shape[0], dtype=bool)
        self._n_finished = 0
        return keep
