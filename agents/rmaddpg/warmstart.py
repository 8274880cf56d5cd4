"""Warm start of the R-MADDPG actors by back-propagation through the unrolled game.

The paper trains the guide and the scout with the critic's gradient (Eqs. 12–13), which reaches the
guide through the scout and the differentiable channel. The same differentiable channel makes a second,
model-based route possible: unroll whole episodes of the game in torch — guide → channel → scout → move,
with the environment's own rules (:mod:`effcomm.envs.rules` with ``xp=torch``) — and follow the gradient
of the episode's return itself, from the end of the episode back to its first message (back-propagation
through time over ``steps_max`` steps). The return is the environment's (Eqs. 9–11): the distance term is
differentiable in the positions; the arrival bonus and the termination are not, so an episode simply
stops contributing after it arrives (a constant mask).

This is a *warm start*, not the paper's algorithm: the ``warm_start`` hyperparameter
(:class:`WarmStartOptions`; the default recipe of ``agents/hyperparams/rmaddpg.yml``) runs such updates of
the actors before R-MADDPG's own training begins (whose critic then learns with the actors frozen for
``actor_start`` updates, see :class:`~agents.rmaddpg.RMADDPG`). Each update is charged
``batch_size x steps_max`` unrolled episode steps against ``effcomm train --timesteps``
(:meth:`WarmStartOptions.episode_steps`), the unit of R-MADDPG's environment steps. Episodes are drawn
from their own torch generator (seeded from the run seed), never from the evaluation streams.

With ``GuideScoutConfig.snr_db_range`` each batch episode draws its own SNR uniformly from the range
(:func:`sample_snr_db`, from the same generator, before the treasures) and its noise is scaled by it; an
SNR-conditioned policy is fed that SNR. A fixed-SNR config draws exactly what it drew before.

On every channel each step's realisation is drawn the way the environment draws it, from the warm start's
generator (:func:`sample_realisations`): the step's standard normals (``normals_per_step`` of them, two on
a complex channel, ``bits`` on a binary one) made into the observation's realisation entry by the channel
(z = σ_z/√2·ε; the binary channels' mask :meth:`Channel.realisation`, ε < Φ⁻¹(pb)), and on Rayleigh the
gain h = ε_h/√2, one a step (fast) or one an episode (block). The message then goes through the policy's
channel layer, so the gradient passes through ``Channel.apply(xp=torch)`` on every channel. An AWGN config
draws exactly what it drew before channels were named.

Shapes: ``B`` episodes, ``T = steps_max`` steps, memories ``(B, gru_size)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.rmaddpg.policies import RMADDPGPolicy
from effcomm.channel import FADING_STD, AWGNChannel, Channel, make_channel
from effcomm.envs import rules
from effcomm.envs.config import GuideScoutConfig


@dataclass(frozen=True)
class WarmStartOptions:
    """Settings of :func:`warm_start`.

    :param updates: gradient steps (0: no warm start).
    :param batch_size: episodes per gradient step.
    :param learning_rate: Adam step size of both actors.
    :param max_grad_norm: gradient-norm clipping (back-propagation through 45 steps can spike).
    :param final_learning_rate: the step size decays linearly to this over the updates.
    :param stages: further stages run after this one, each a mapping of the fields above except
        ``stages`` and ``skip_spikes`` (for example a larger batch at a smaller step size once the failures
        are rare, so that each batch holds some of the rare slow episodes). Each stage has its own linear
        decay; the warm start's length is :attr:`total_updates`.
    :param skip_spikes: the spike guard of every stage (0: off, the default): an update whose gradient norm
        before clipping exceeds ``skip_spikes`` times the median of the last :data:`SPIKE_WINDOW` updates'
        norms (skipped ones included, so that a lasting rise is followed after half a window) is skipped —
        its batch drawn, no optimizer step, Adam's moments untouched. Clipping alone still takes a full
        clipped step in the spike's direction and inflates Adam's moments for hundreds of updates; on the
        binary channels such spikes (10²–10⁷× the calm norm) preceded every collapse we measured. The guard
        looks only once :data:`SPIKE_MIN_HISTORY` norms are known.
    """

    updates: int = 0
    batch_size: int = 256
    learning_rate: float = 1e-3
    final_learning_rate: float = 1e-4
    max_grad_norm: float = 1.0
    stages: tuple[Any, ...] = ()
    skip_spikes: float = 0.0

    def __post_init__(self) -> None:
        stages = []
        for stage in self.stages or ():
            if isinstance(stage, WarmStartOptions):
                stage = {f: getattr(stage, f) for f in STAGE_FIELDS}
            if not isinstance(stage, dict) or not set(stage) <= set(STAGE_FIELDS):
                raise ValueError(
                    f"each warm start stage must be a mapping of {', '.join(STAGE_FIELDS)}; got {stage!r}"
                )
            stages.append(WarmStartOptions(**stage))
        object.__setattr__(self, "stages", tuple(stages))
        for name in ("updates", "batch_size"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int)
                or value < (0 if name == "updates" else 1)
            ):
                raise ValueError(
                    f"warm start {name} must be an integer >= {0 if name == 'updates' else 1}, got {value!r}"
                )
        for name in ("learning_rate", "max_grad_norm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"warm start {name} must be > 0, got {value!r}")
        spikes = self.skip_spikes
        if (
            isinstance(spikes, bool)
            or not isinstance(spikes, int | float)
            or not (spikes == 0 or (math.isfinite(spikes) and spikes > 1))
        ):
            raise ValueError(f"warm start skip_spikes must be 0 (off) or a factor > 1, got {spikes!r}")
        if not (
            math.isfinite(self.final_learning_rate) and 0 <= self.final_learning_rate <= self.learning_rate
        ):
            raise ValueError("warm start final_learning_rate must be within [0, learning_rate]")

    @property
    def total_updates(self) -> int:
        """Updates of this stage and the ones after it."""
        return self.updates + sum(stage.updates for stage in self.stages)

    def at(self, update: int) -> tuple[WarmStartOptions, float]:
        """The stage that update number ``update`` (0-based, over all stages) belongs to, and the learning
        rate of that update (linear within its stage).

        :param update: 0 ≤ update < :attr:`total_updates`.
        """
        for stage in (self, *self.stages):
            if update < stage.updates:
                frac = update / max(stage.updates - 1, 1)
                return stage, stage.learning_rate + frac * (stage.final_learning_rate - stage.learning_rate)
            update -= stage.updates
        raise IndexError(f"update {update} is past the warm start's {self.total_updates} updates")

    def episode_steps(self, updates: int, steps_max: int) -> int:
        """The unrolled episode steps the first ``updates`` updates are charged: each unrolls its batch
        to the horizon, ``batch_size x steps_max`` steps (episodes that arrive sooner stop sooner, so
        this bounds the steps played), the unit of R-MADDPG's environment steps.

        :param updates: 0 ≤ updates ≤ :attr:`total_updates`. :param steps_max: the game's horizon.
        """
        total, left = 0, updates
        for stage in (self, *self.stages):
            n = min(left, stage.updates)
            total, left = total + n * stage.batch_size * steps_max, left - n
        return total

    def updates_within(self, budget: int, steps_max: int) -> int:
        """How many leading updates fit in ``budget`` unrolled episode steps (:meth:`episode_steps`).

        :param budget: episode steps. :param steps_max: the game's horizon.
        """
        done = 0
        for stage in (self, *self.stages):
            cost = stage.batch_size * steps_max
            n = min(stage.updates, max(budget, 0) // cost)
            done, budget = done + n, budget - n * cost
            if n < stage.updates:
                break
        return done


STAGE_FIELDS = ("updates", "batch_size", "learning_rate", "final_learning_rate", "max_grad_norm")
#: The spike guard's memory (``WarmStartOptions.skip_spikes``): the last updates' gradient norms.
SPIKE_WINDOW = 50
#: Norms the spike guard needs before it skips anything.
SPIKE_MIN_HISTORY = 10


def is_spike(norm: float, history: list[float], factor: float) -> bool:
    """Whether an update of gradient norm ``norm`` is a spike to skip: ``factor > 0``, at least
    :data:`SPIKE_MIN_HISTORY` earlier norms, and ``norm > factor x`` their median (a non-finite norm is
    always one once the guard looks). :param norm: before clipping. :param history: the last
    :data:`SPIKE_WINDOW` norms, oldest first. :param factor: ``WarmStartOptions.skip_spikes``."""
    if factor <= 0 or len(history) < SPIKE_MIN_HISTORY:
        return False
    return not math.isfinite(norm) or norm > factor * float(np.median(history))


def sample_snr_db(
    config: GuideScoutConfig, n: int, generator: torch.Generator, device: torch.device
) -> torch.Tensor | None:
    """Per-episode SNRs ``(n, 1)`` in dB, uniform on ``snr_db_range``; None (drawing nothing) for a
    fixed-SNR config.

    :param config: the game. :param n: episodes. :param generator: torch generator (CPU).
    :param device: where the tensor goes.
    """
    if config.snr_db_range is None:
        return None
    lo, hi = config.snr_db_range
    u = torch.rand((n, 1), generator=generator, dtype=torch.float64)
    return (lo + (hi - lo) * u).to(torch.float32).to(device)


def observed_realisation(
    channel: Channel, eps: torch.Tensor, std: float | torch.Tensor | None
) -> torch.Tensor:
    """The observation's realisation entry from standard normals ``(..., width)``, as the environment
    makes it (:func:`effcomm.envs.guide_scout.observed_realisation`): z = std·ε on a complex channel, the
    binary channels' 0/1 mask (:meth:`Channel.realisation`) otherwise.

    :param channel: the channel. :param eps: the normals. :param std: σ_z/√2 (a number or broadcastable).
    """
    if channel.bits:
        mask = channel.realisation(eps.detach().cpu().numpy().astype(np.float64), None).mask
        return torch.from_numpy(np.asarray(mask, dtype=np.float32)).to(eps.device)
    assert std is not None
    return std * eps


def fading_gains(channel: Channel, steps: int, n: int, generator: torch.Generator) -> torch.Tensor | None:
    """A fading channel's gains ``(steps, n, 2)`` (Re h, Im h) = ε_h/√2 from ``generator``: one a step
    (fast fading) or one an episode repeated over its steps (block fading); None without fading.

    :param channel: the channel. :param steps: steps. :param n: episodes. :param generator: torch generator.
    """
    if channel.fading is None:
        return None
    shape = (steps, n, 2) if channel.fading == "fast" else (n, 2)
    h = FADING_STD * torch.randn(shape, generator=generator)
    return h if channel.fading == "fast" else h.unsqueeze(0).expand(steps, n, 2).contiguous()


def sample_realisations(
    config: GuideScoutConfig,
    n: int,
    generator: torch.Generator,
    device: torch.device,
    snr_db: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Treasures ``(n, 2)`` and every step's channel realisation, keyed as the observation's entries:
    the channel's realisation key (``noise`` ``(T, n, 2)`` already scaled by σ_z/√2, or ``flips`` /
    ``erasures`` ``(T, n, bits)``) and ``h`` ``(T, n, 2)`` on a fading channel.

    :param config: the game. :param n: episodes. :param generator: torch generator (CPU).
    :param device: where the tensors go. :param snr_db: as :func:`sample_episodes`.
    """
    channel = make_channel(config)
    if not channel.bits and channel.fading is None:
        g, z = sample_episodes(config, n, generator, device, snr_db=snr_db)
        return g, {"noise": z}
    if (snr_db is None) != (config.snr_db_range is None):
        raise ValueError("snr_db is needed exactly when the config draws the SNR per episode (snr_db_range)")
    g = _treasures(config, n, generator)
    eps = torch.randn((config.steps_max, n, channel.normals_per_step), generator=generator)
    std: float | torch.Tensor | None = None
    if not channel.bits:
        std = (
            channel.noise_std_per_axis
            if snr_db is None
            else torch.sqrt(10.0 ** (-snr_db.detach().cpu().to(torch.float64) / 10.0) / 2.0)
            .reshape(1, n, 1)
            .to(torch.float32)
        )
    draws = {channel.realisation_key: observed_realisation(channel, eps, std).to(torch.float32).to(device)}
    h = fading_gains(channel, config.steps_max, n, generator)
    if h is not None:
        draws["h"] = h.to(device)
    return g.to(device), draws


def _treasures(config: GuideScoutConfig, n: int, generator: torch.Generator) -> torch.Tensor:
    """Treasures ``(n, 2)`` uniform on the integer grid (float32, CPU)."""
    return torch.stack(
        (
            torch.randint(0, config.height + 1, (n,), generator=generator),
            torch.randint(0, config.width + 1, (n,), generator=generator),
        ),
        dim=1,
    ).to(torch.float32)


def sample_episodes(
    config: GuideScoutConfig,
    n: int,
    generator: torch.Generator,
    device: torch.device,
    snr_db: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Treasures ``(n, 2)`` uniform on the integer grid and the channel's noise ``(T, n, 2)`` already scaled
    by σ_z/√2 (per episode with ``snr_db``).

    :param config: the game. :param n: episodes. :param generator: torch generator (CPU).
    :param device: where the tensors go.
    :param snr_db: the episodes' SNRs ``(n, 1)`` from :func:`sample_snr_db`; required (and only allowed)
        when the config has ``snr_db_range``.
    :raises ValueError: ``snr_db`` missing for a ranged config or given for a fixed one.
    """
    if (snr_db is None) != (config.snr_db_range is None):
        raise ValueError("snr_db is needed exactly when the config draws the SNR per episode (snr_db_range)")
    g = _treasures(config, n, generator)
    eps = torch.randn((config.steps_max, n, 2), generator=generator)
    if snr_db is None:
        z = AWGNChannel(config.snr_db).noise_std_per_axis * eps
    else:  # σ_z/√2 per episode, as the environment scales it (effcomm.envs.game.noise_std_per_axis)
        sd = torch.sqrt(10.0 ** (-snr_db.detach().cpu().to(torch.float64) / 10.0) / 2.0)
        z = (sd.reshape(1, n, 1) * eps).to(torch.float32)
    return g.to(device), z.to(device)


def game_step(
    policy: RMADDPGPolicy,
    config: GuideScoutConfig,
    px: torch.Tensor,
    py: torch.Tensor,
    g: torch.Tensor,
    xi: torch.Tensor,
    b1: torch.Tensor,
    b2: torch.Tensor,
    z: torch.Tensor,
    snr: torch.Tensor | None = None,
    h: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One step of the game in torch, differentiable in the actors' outputs: o₁ = (p, g) → m = π_θ1(o₁, b₁)
    → m̂ = Channel.apply(m, realisation) (the policy's channel layer, Eq. 13: P(m) + z on AWGN) →
    a = π_θ2(m̂, p, ξ, b₂) → p' (the game's move) and the step's reward (Eqs. 9–11), all with
    :mod:`effcomm.envs.rules`.

    :param policy: the actors. :param config: the game.
    :param px: positions ``(B,)``. :param py: positions ``(B,)``. :param g: treasures ``(B, 2)``.
    :param xi: context bits ``(B,)``. :param b1: the guide's memory ``(B, H)``.
    :param b2: the scout's memory ``(B, H)``.
    :param z: the step's realisation entry: the scaled channel noise ``(B, 2)``, or a binary channel's
        mask ``(B, bits)``.
    :param snr: the rows' SNRs ``(B, 1)`` for an SNR-conditioned policy (None: not fed).
    :param h: the step's fading gains ``(B, 2)`` on a fading channel (None otherwise).
    :return: ``(px', py', reward, terminated, dist_inf, b1', b2')``; ``terminated`` and ``dist_inf`` (the
        L∞ distance after the move) are what the next ξ and the arrival test read.
    """
    k = float(config.k)
    p = torch.stack((px, py), dim=1)
    o1 = torch.cat((p, g), dim=1)
    # (A policy without the SNR feature is called exactly as before the feature existed.)
    m, b1 = policy.guide(o1, b1) if snr is None else policy.guide(o1, b1, snr_db=snr)
    if h is None:
        mhat = policy.channel(m, z)
        o2 = torch.cat((p, xi.to(p.dtype).unsqueeze(1)), dim=1)
        a, b2 = policy.scout(mhat, o2, b2) if snr is None else policy.scout(mhat, o2, b2, snr_db=snr)
    else:
        mhat = policy.channel(m, z, h)
        o2 = torch.cat((p, xi.to(p.dtype).unsqueeze(1)), dim=1)
        a, b2 = policy.scout(mhat, o2, b2, snr_db=snr, h=h)
    px_new = rules.move(px, k * a[:, 0], k, float(config.height), xp=torch)
    py_new = rules.move(py, k * a[:, 1], k, float(config.width), xp=torch)
    if config.reward_distance == "after":
        ux, uy = g[:, 0] - px_new, g[:, 1] - py_new
    else:
        ux, uy = g[:, 0] - px, g[:, 1] - py
    dist_inf = rules.linf(g[:, 0] - px_new, g[:, 1] - py_new, xp=torch)
    terminated = rules.arrived(dist_inf).detach()
    reward = rules.shaping_reward(ux, uy, config.steps_max, terminated, xp=torch)
    return px_new, py_new, reward, terminated, dist_inf, b1, b2


def unrolled_return(
    policy: RMADDPGPolicy,
    config: GuideScoutConfig,
    g: torch.Tensor,
    z: torch.Tensor | dict[str, torch.Tensor],
    snr_db: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Play whole episodes of the game in torch and return each episode's return (Eqs. 9–11) and arrival.

    Each step is the game's: o₁ = (p, g) → m = π_θ1(o₁, b₁) → m̂ = P(m) + z → a = π_θ2(m̂, p, ξ, b₂) →
    p' = clip(p + clip(k·a, −k, k), world) (:func:`effcomm.envs.rules.move`), the reward of the step from
    :func:`effcomm.envs.rules.shaping_reward`, ξ and the arrival test from the same module. Episodes that
    arrived stop contributing (as the environment ends them).

    :param policy: the actors (the critic is not used).
    :param config: the game.
    :param g: treasures ``(B, 2)``.
    :param z: scaled channel noise ``(T, B, 2)``, or the realisations of :func:`sample_realisations`
        (the realisation entry ``(T, B, ·)`` and, on a fading channel, ``h`` ``(T, B, 2)``).
    :param snr_db: the episodes' SNRs ``(B, 1)`` (those that scaled ``z``); an SNR-conditioned policy
        is fed them (default: the config's fixed ``snr_db`` in every row). Unused by other policies.
    :return: returns ``(B,)`` (differentiable) and arrival flags ``(B,)``.
    :raises ValueError: an SNR-conditioned policy on a ranged config without ``snr_db``.
    """
    n, device = g.shape[0], g.device
    gains: torch.Tensor | None = None
    if isinstance(z, dict):
        gains = z.get("h")
        z = z[policy.realisation_key]
    k = float(config.k)
    rows = torch.arange(n, device=device)  # original index of each running episode
    px = torch.full((n,), config.start[0], device=device)
    py = torch.full((n,), config.start[1], device=device)
    hid = policy.initial_hidden(n)
    b1, b2 = hid.b1, hid.b2
    total = torch.zeros(n, device=device)
    arrived_all = torch.zeros(n, dtype=torch.bool, device=device)
    xi = rules.context_bit(rules.linf(g[:, 0] - px, g[:, 1] - py, xp=torch), k, config.context)
    snr: torch.Tensor | None = None
    if policy.observe_snr:
        if snr_db is None:
            if config.snr_db_range is not None:
                raise ValueError("an SNR-conditioned policy needs the episodes' snr_db (snr_db_range)")
            snr_db = torch.full((n, 1), config.snr_db, device=device)
        snr = snr_db.to(device=device, dtype=torch.float32).reshape(n, 1)
    for t in range(config.steps_max):
        px_new, py_new, reward, terminated, dist_inf, b1, b2 = game_step(
            policy, config, px, py, g, xi, b1, b2, z[t, rows], snr, None if gains is None else gains[t, rows]
        )
        total = total.index_add(0, rows, reward)
        xi = rules.context_bit(dist_inf.detach(), k, config.context)
        px, py = px_new, py_new
        if bool(terminated.any()):  # arrived episodes end, as in the environment: drop their rows
            arrived_all[rows[terminated]] = True
            keep = torch.nonzero(~terminated).squeeze(1)
            if keep.numel() == 0:
                break
            rows, px, py, g, xi, b1, b2 = (x.index_select(0, keep) for x in (rows, px, py, g, xi, b1, b2))
            if snr is not None:
                snr = snr.index_select(0, keep)
    return total, arrived_all


def warm_start(
    policy: RMADDPGPolicy,
    config: GuideScoutConfig,
    options: WarmStartOptions,
    seed: int,
    log: Callable[[int, dict[str, Any]], None] | None = None,
    log_every: int = 50,
    checkpoint: Path | None = None,
    max_updates: int | None = None,
    on_update: Callable[[int, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Train the guide and scout of ``policy`` by gradient ascent on the unrolled game's return.

    The actors' online weights are updated with their own Adam optimizer (the policy's optimizers and
    the critic are left alone) and copied into the target actors at the end. With ``checkpoint``, the
    state (actors, optimizer, episode generator, update count) is written there atomically every
    ``log_every`` updates, and a checkpoint already there is continued exactly where it stopped (the same
    updates as an uninterrupted run); it is removed when the warm start is complete.

    :param policy: the R-MADDPG policy (modified in place).
    :param config: the game (its SNR, or its per-episode range, sets the emulated channel's noise).
    :param options: see :class:`WarmStartOptions`.
    :param seed: seed of the warm start's own episode generator.
    :param log: called as ``log(update, {"return": …, "p_fail_batch": …})`` every ``log_every`` updates.
    :param log_every: updates between calls of ``log`` (and checkpoints).
    :param checkpoint: where to keep the resumable state (None: nowhere).
    :param max_updates: stop after this many updates (a budget): the first updates of the full schedule,
        with its stages and step sizes; None: all :attr:`WarmStartOptions.total_updates`.
    :param on_update: called as ``on_update(update, summary)`` after every update (monitoring).
    :return: a summary (updates, seconds, last batch's mean return and failure rate, its size, the step
        size, the gradient norm before clipping and the updates the spike guard skipped).
    """
    generator = torch.Generator().manual_seed(int(seed))
    params = [*policy.guide_net.parameters(), *policy.scout_net.parameters()]
    optimizer = torch.optim.Adam(params, lr=options.learning_rate)
    first, elapsed = 0, 0.0
    norms: list[float] = []  # the spike guard's window (kept in the checkpoint)
    skipped = 0
    if checkpoint is not None and checkpoint.is_file():
        state = load_checkpoint(checkpoint)
        policy.guide_net.load_state_dict(state["guide"])
        policy.scout_net.load_state_dict(state["scout"])
        optimizer.load_state_dict(state["optimizer"])
        generator.set_state(state["generator"])
        first, elapsed = int(state["update"]), float(state["seconds"])
        norms, skipped = [float(x) for x in state.get("norms", [])], int(state.get("skipped", 0))
    start = time.perf_counter() - elapsed
    policy.set_training_mode(True)
    summary: dict[str, Any] = {"updates": first, "resumed_at": first}
    total = options.total_updates if max_updates is None else min(max_updates, options.total_updates)
    for update in range(first, total):
        stage, lr = options.at(update)
        for group in optimizer.param_groups:
            group["lr"] = lr
        snr_db = sample_snr_db(config, stage.batch_size, generator, policy.device)
        g, draws = sample_realisations(config, stage.batch_size, generator, policy.device, snr_db=snr_db)
        returns, arrived = unrolled_return(policy, config, g, draws, snr_db=snr_db)
        loss = -returns.mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(params, stage.max_grad_norm)
        spike = is_spike(float(grad_norm), norms, options.skip_spikes)
        if spike:
            skipped += 1
        else:
            optimizer.step()
        if options.skip_spikes > 0:
            norms = [*norms, float(grad_norm)][-SPIKE_WINDOW:]
        summary = {
            "updates": update + 1,
            "resumed_at": first,
            "return": float(returns.detach().mean()),
            "p_fail_batch": float(1.0 - arrived.float().mean()),
            "batch_size": stage.batch_size,
            "learning_rate": lr,
            "grad_norm": float(grad_norm),
            "skipped": skipped,
            "seconds": round(time.perf_counter() - start, 1),
        }
        if on_update is not None:
            on_update(update + 1, summary)
        if (update + 1) % log_every == 0 or update + 1 == total:
            if checkpoint is not None and update + 1 < total:
                save_checkpoint(
                    checkpoint,
                    policy,
                    optimizer,
                    generator,
                    update + 1,
                    summary["seconds"],
                    norms,
                    skipped,
                    summary["return"],
                )
            if log is not None:
                log(update + 1, summary)
    with torch.no_grad():
        for online, target in (
            (policy.guide_net, policy.guide_target),
            (policy.scout_net, policy.scout_target),
        ):
            target.load_state_dict(online.state_dict())
    policy.set_training_mode(False)
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)
    return summary


def save_checkpoint(
    path: Path,
    policy: RMADDPGPolicy,
    optimizer: Any,
    generator: torch.Generator,
    update: int,
    seconds: float,
    norms: list[float] | None = None,
    skipped: int = 0,
    last_return: float | None = None,
) -> None:
    """Write the warm start's resumable state atomically (a crash never leaves a truncated file); ``norms``
    and ``skipped`` are the spike guard's window and count, ``last_return`` the last batch's mean return."""
    import io

    from effcomm.io import atomic_write_bytes

    buffer = io.BytesIO()
    torch.save(
        {
            "guide": policy.guide_net.state_dict(),
            "scout": policy.scout_net.state_dict(),
            "optimizer": optimizer.state_dict(),
            "generator": generator.get_state(),
            "update": update,
            "seconds": seconds,
            "norms": list(norms or []),
            "skipped": skipped,
            "return": last_return,
        },
        buffer,
    )
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a warm-start checkpoint. :param path: the file. :raises ValueError: unreadable or foreign."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad checkpoint
        raise ValueError(f"{path}: not a readable warm-start checkpoint ({type(exc).__name__})") from None
    needed = {"guide", "scout", "optimizer", "generator", "update", "seconds"}
    if not isinstance(state, dict) or not needed <= set(state):
        raise ValueError(f"{path}: not a warm-start checkpoint (missing {sorted(needed - set(state or {}))})")
    return state
