"""SHAC: short-horizon actor-critic through the differentiable game, a training route for R-MADDPG's actors.

The warm start (:mod:`agents.rmaddpg.warmstart`) follows the gradient of the return of whole unrolled
episodes; the arrival bonus and the termination of Eqs. (9)–(10) are not differentiable, so only the
distance term of Eq. (11) reaches the actors. SHAC (Xu et al., "Accelerated Policy Learning with Parallel
Differentiable Simulation", ICLR 2022) cuts the unroll into windows of ``h`` steps and closes each window
with a learned value of the state it ends in:

* actors (guide θ₁ and scout θ₂, through the differentiable channel of Eq. 13): gradient ascent on

  ``J(θ) = 1/(B·h) Σ_episodes [ Σ_{t<h} γ^(t−t₀) r_t + γ^(h−t₀) V_ψ⁻(s_h) ]``

  where ``t₀`` is the step at which the row's episode began inside the window (0 if it began before), the
  rewards are the game's (Eqs. 9–11, :func:`effcomm.envs.rules.shaping_reward`), and a row whose episode
  ended inside the window (arrival or the horizon ``steps_max``) contributes no value for that episode.
  ``V_ψ⁻`` is differentiable in the positions and the agents' memories at the window's end: that gradient
  carries the arrival bonus and the termination into the actors;
* critic ``V_ψ`` on the same rollouts (detached), regressed on TD(λ) targets computed with every reward
  (arrival bonus included) and the terminations (:func:`td_lambda_targets`):

  ``G_t = r_t + γ (1 − d_t) [ (1 − λ) V_ψ⁻(s_{t+1}) + λ G_{t+1} ]``,
  ``G_{h−1} = r_{h−1} + γ (1 − d_{h−1}) V_ψ⁻(s_h)``

  with ``ψ⁻ ← τ_V ψ + (1 − τ_V) ψ⁻`` after each update (SHAC's target critic).

The value net sees the full state the future depends on (:func:`value_features`): the treasure g, the
position p (and the policy's displacement features), ξ, the step count t / steps_max, both agents'
memories b₁ and b₂ (the actors are recurrent) and, for an SNR-conditioned policy, the SNR.

Episodes: ``batch_size`` episodes run side by side; each window continues from the previous window's end
(positions, memories detached, ξ, step count, the same treasure), and a row whose episode ends (arrival, or
``steps_max`` steps) starts a new episode on the next step (new treasure, zero memories, step 0): SHAC's
style, so no step of the batch is wasted. Treasures, SNRs (ranged configs) and channel noise come from
SHAC's own torch generator (seeded from the run seed), never from the evaluation streams. Each step's
channel realisation is drawn as the environment draws it
(:func:`agents.rmaddpg.warmstart.observed_realisation`: z = σ_z/√2·ε, or a binary channel's mask from
``bits`` normals; on Rayleigh the gain ε_h/√2, every step for fast fading, once an episode for block
fading, kept in the rollout) and the message goes through the policy's channel layer
(``Channel.apply(xp=torch)``); an AWGN config draws exactly what it drew before.

Deployed actors: the online actors at the end (``deploy="online"``) or their Polyak averages
``θ̄ ← τ_A θ + (1 − τ_A) θ̄`` kept in the policy's target actors (``deploy="averaged"``); both are written
into the online and target actors of the saved model, so every tool plays the deployed ones.

Shapes: ``B`` episodes, ``h`` steps a window, memories ``(B, gru_size)``.
"""

from __future__ import annotations

import copy
import io
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
from torch import nn

from agents.rmaddpg.policies import RMADDPGPolicy
from agents.rmaddpg.warmstart import fading_gains, game_step, observed_realisation, sample_snr_db
from effcomm.channel import AWGNChannel, make_channel
from effcomm.envs import rules
from effcomm.envs.config import GuideScoutConfig

#: Deployable actor sets (:attr:`ShacOptions.deploy`).
DEPLOY_CHOICES = ("online", "averaged")


def _integer(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"shac {name} must be an integer >= {low}, got {value!r}")


def _number(name: str, value: Any, low: float, high: float, low_open: bool) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > low if low_open else value >= low) and value <= high
    bracket = "(" if low_open else "["
    if not ok:
        raise ValueError(f"shac {name} must be in {bracket}{low}, {high}], got {value!r}")


@dataclass(frozen=True)
class ShacOptions:
    """Settings of :func:`shac`.

    :param updates: SHAC updates (0: none); each is one window of ``horizon`` steps of the batch.
    :param horizon: h, the window's length in steps.
    :param batch_size: B, episodes played side by side.
    :param learning_rate: Adam step size of both actors at the first actor update.
    :param final_learning_rate: the actors' step size decays linearly to this over the actor updates.
    :param critic_learning_rate: Adam step size of the value net (constant).
    :param critic_iterations: passes over each window's samples (B·h states) per update.
    :param critic_minibatches: minibatches per pass.
    :param lam: λ of the TD(λ) targets.
    :param gamma: discount γ of the window's objective and of the targets.
    :param max_grad_norm: gradient-norm clipping of the actors and of the value net.
    :param value_net_arch: hidden widths of the value net (``Linear → LayerNorm → ELU`` each).
    :param value_tau: τ_V, weight of the online value net in the target value net's Polyak update
        (1: the target is the online net).
    :param actor_tau: τ_A, weight of the online actors in the averaged actors' Polyak update.
    :param critic_warmup: leading updates that train the value net only (the actors play but do not
        learn): a fine-tuned model's actors are not pushed around by an untrained value.
    :param deploy: the actors the run ends with: ``online`` or ``averaged`` (the Polyak averages).
    :param memory_gradient: let the window's end value pass its gradient into the agents' memories
        b₁, b₂ as well as into the position (False: the memories enter the value detached; the actors
        then cannot steer their memories toward states the value over-rates).
    """

    updates: int = 0
    horizon: int = 15
    batch_size: int = 1024
    learning_rate: float = 1e-4
    final_learning_rate: float = 1e-5
    critic_learning_rate: float = 1e-3
    critic_iterations: int = 4
    critic_minibatches: int = 4
    lam: float = 0.95
    gamma: float = 0.99
    max_grad_norm: float = 1.0
    value_net_arch: tuple[int, ...] = (128, 128)
    value_tau: float = 0.8
    actor_tau: float = 0.05
    critic_warmup: int = 0
    deploy: str = "online"
    memory_gradient: bool = False

    def __post_init__(self) -> None:
        _integer("updates", self.updates, 0)
        _integer("horizon", self.horizon, 1)
        _integer("batch_size", self.batch_size, 1)
        _integer("critic_iterations", self.critic_iterations, 1)
        _integer("critic_minibatches", self.critic_minibatches, 1)
        _integer("critic_warmup", self.critic_warmup, 0)
        for name in ("learning_rate", "critic_learning_rate", "max_grad_norm"):
            _number(name, getattr(self, name), 0.0, math.inf, True)
        _number("final_learning_rate", self.final_learning_rate, 0.0, self.learning_rate, False)
        _number("lam", self.lam, 0.0, 1.0, False)
        _number("gamma", self.gamma, 0.0, 1.0, True)
        _number("value_tau", self.value_tau, 0.0, 1.0, True)
        _number("actor_tau", self.actor_tau, 0.0, 1.0, True)
        arch = self.value_net_arch
        if (
            not isinstance(arch, list | tuple)
            or not arch
            or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in arch)
        ):
            raise ValueError(f"shac value_net_arch must be a non-empty list of widths >= 1, got {arch!r}")
        object.__setattr__(self, "value_net_arch", tuple(arch))
        if not isinstance(self.memory_gradient, bool):
            raise ValueError(f"shac memory_gradient must be true or false, got {self.memory_gradient!r}")
        if self.deploy not in DEPLOY_CHOICES:
            raise ValueError(f"shac deploy must be one of {', '.join(DEPLOY_CHOICES)}, got {self.deploy!r}")
        if self.critic_minibatches > self.batch_size * self.horizon:
            raise ValueError("shac critic_minibatches must be at most batch_size x horizon")

    @classmethod
    def from_mapping(cls, table: Any) -> ShacOptions:
        """The options of a ``shac`` hyperparameter (a mapping of the fields; None or {}: no SHAC).

        :raises ValueError: not a mapping, an unknown field or a bad value.
        """
        table = table or {}
        if not isinstance(table, dict):
            raise ValueError(f"shac must be a mapping of ShacOptions fields, got {table!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(f"unknown shac field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**table)

    def learning_rate_at(self, update: int) -> float:
        """The actors' step size at ``update`` (0-based): linear from :attr:`learning_rate` at the first
        actor update (after :attr:`critic_warmup`) to :attr:`final_learning_rate` at the last."""
        actor_updates = self.updates - self.critic_warmup
        frac = max(update - self.critic_warmup, 0) / max(actor_updates - 1, 1)
        return self.learning_rate + min(frac, 1.0) * (self.final_learning_rate - self.learning_rate)

    def episode_steps(self, updates: int) -> int:
        """Game steps the first ``updates`` updates play, ``updates x batch_size x horizon`` (the unit of
        ``effcomm train --timesteps``)."""
        return max(min(updates, self.updates), 0) * self.batch_size * self.horizon

    def updates_within(self, budget: int) -> int:
        """How many leading updates fit in ``budget`` game steps. :param budget: steps."""
        return min(self.updates, max(budget, 0) // (self.batch_size * self.horizon))


class ValueNet(nn.Module):
    """V_ψ(s): an MLP ``(Linear → LayerNorm → ELU)* → Linear`` on :func:`value_features`, its output in
    units of the arrival reward (the returns lie within about ±10).

    :param in_dim: input features. :param net_arch: hidden widths.
    """

    def __init__(self, in_dim: int, net_arch: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        last = in_dim
        for width in net_arch:
            layers += [nn.Linear(last, width), nn.LayerNorm(width), nn.ELU()]
            last = width
        layers.append(nn.Linear(last, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """:param x: ``(n, in_dim)``. :return: values ``(n,)``."""
        return rules.ARRIVAL_REWARD * self.net(x).squeeze(-1)


@dataclass
class Rollout:
    """The state of the batch between windows (all ``(B, …)``, detached): treasure, position, ξ, steps
    played in the running episode, the agents' memories, the episodes' SNRs (ranged configs), the channel's
    noise standard deviation per axis, the discount accumulated since the episode began in this window."""

    g: torch.Tensor
    px: torch.Tensor
    py: torch.Tensor
    xi: torch.Tensor
    t: torch.Tensor
    b1: torch.Tensor
    b2: torch.Tensor
    snr_db: torch.Tensor | None
    noise_std: torch.Tensor
    h: torch.Tensor | None = None  # (B, 2) the episodes' block-fading gains (block fading only)

    def tensors(self) -> dict[str, torch.Tensor | None]:
        """Its fields by name (for a checkpoint)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def value_features(
    policy: RMADDPGPolicy,
    config: GuideScoutConfig,
    px: torch.Tensor,
    py: torch.Tensor,
    g: torch.Tensor,
    xi: torch.Tensor,
    t: torch.Tensor,
    b1: torch.Tensor,
    b2: torch.Tensor,
    snr_db: torch.Tensor | None,
) -> torch.Tensor:
    """The value net's input: the policy's state features of (p, g) (:meth:`RMADDPGPolicy.state_features`),
    ξ, t / steps_max, b₁, b₂ and (SNR-conditioned policies) the SNR feature. Differentiable in p, b₁, b₂.

    :param policy: the actors' policy (feature maps). :param config: the game. :param px: ``(B,)``.
    :param py: ``(B,)``. :param g: ``(B, 2)``. :param xi: ``(B,)`` bool. :param t: ``(B,)`` steps played.
    :param b1: ``(B, gru)``. :param b2: ``(B, gru)``. :param snr_db: ``(B, 1)`` or None.
    """
    o1 = torch.cat((torch.stack((px, py), dim=1), g), dim=1)
    parts = [
        policy.state_features(o1),
        xi.to(o1.dtype).unsqueeze(1),
        (t.to(o1.dtype) / float(config.steps_max)).unsqueeze(1),
        b1,
        b2,
    ]
    if policy.observe_snr:
        assert snr_db is not None
        parts.append(policy.snr_features(snr_db))
    return torch.cat(parts, dim=1)


def value_input_dim(policy: RMADDPGPolicy) -> int:
    """Width of :func:`value_features` for ``policy``."""
    return 8 + 2 + 2 * policy.gru_size + (1 if policy.observe_snr else 0)


def td_lambda_targets(
    rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, gamma: float, lam: float
) -> torch.Tensor:
    """TD(λ) targets of one window, computed backwards from its end (SHAC's critic targets):
    ``G_t = r_t + γ (1 − d_t) [(1 − λ) V(s_{t+1}) + λ G_{t+1}]`` with ``G_h ≡ V(s_h)``.

    :param rewards: ``(h, B)`` rewards r_t of the window's steps.
    :param values: ``(h + 1, B)`` values V(s_t) of the states before each step and after the last.
    :param dones: ``(h, B)`` 1 where the episode ended at step t (arrival or the horizon): no bootstrap;
        ``values[t + 1]`` of such a row is then a new episode's, which the target ignores.
    :param gamma: γ. :param lam: λ.
    :return: ``(h, B)`` targets.
    """
    h = rewards.shape[0]
    targets = torch.empty_like(rewards)
    nxt = values[h]
    for t in range(h - 1, -1, -1):
        keep = 1.0 - dones[t].to(rewards.dtype)
        bootstrap = values[t + 1] if t == h - 1 else (1.0 - lam) * values[t + 1] + lam * nxt
        targets[t] = rewards[t] + gamma * keep * bootstrap
        nxt = targets[t]
    return targets


def _polyak(online: nn.Module, target: nn.Module, tau: float) -> None:
    with torch.no_grad():
        for p, q in zip(online.parameters(), target.parameters(), strict=True):
            q.mul_(1.0 - tau).add_(p, alpha=tau)


class Shac:
    """The state of one SHAC run (networks, optimizers, generator, the batch's rollout); :func:`shac` is
    the loop. :param policy: the R-MADDPG policy (its actors are trained in place). :param config: the
    game. :param options: the settings. :param seed: seed of SHAC's own generator."""

    def __init__(
        self, policy: RMADDPGPolicy, config: GuideScoutConfig, options: ShacOptions, seed: int
    ) -> None:
        self.policy, self.config, self.options = policy, config, options
        self.device = policy.device
        self.channel = make_channel(config)
        self.generator = torch.Generator().manual_seed(int(seed))
        torch_state = torch.random.get_rng_state()
        torch.manual_seed(int(seed))  # the value net's initialisation, from the run seed
        self.value = ValueNet(value_input_dim(policy), options.value_net_arch).to(self.device)
        torch.random.set_rng_state(torch_state)
        self.value_target = copy.deepcopy(self.value).requires_grad_(False)
        self.actor_params = [*policy.guide_net.parameters(), *policy.scout_net.parameters()]
        self.actor_optimizer = torch.optim.Adam(self.actor_params, lr=options.learning_rate)
        self.critic_optimizer = torch.optim.Adam(self.value.parameters(), lr=options.critic_learning_rate)
        self.update = 0
        self.seconds = 0.0
        self.rollout = self.new_rollout()
        # The averaged actors start as the online ones (the policy's target actors hold them).
        for online, target in self.actor_pairs():
            target.load_state_dict(online.state_dict())

    def actor_pairs(self) -> list[tuple[nn.Module, nn.Module]]:
        """(online, averaged) actor pairs: the guide's and the scout's."""
        return [
            (self.policy.guide_net, self.policy.guide_target),
            (self.policy.scout_net, self.policy.scout_target),
        ]

    # -- episodes -------------------------------------------------------------------------------------
    def draw_episodes(self, n: int) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """``n`` new episodes: treasures ``(n, 2)`` uniform on the grid, SNRs ``(n, 1)`` (ranged configs,
        else None) and the channel's σ_z/√2 ``(n, 1)``."""
        config = self.config
        snr_db = sample_snr_db(config, n, self.generator, self.device)
        g = torch.stack(
            (
                torch.randint(0, config.height + 1, (n,), generator=self.generator),
                torch.randint(0, config.width + 1, (n,), generator=self.generator),
            ),
            dim=1,
        ).to(torch.float32)
        if self.channel.bits:  # no noise: the binary channels' masks need no σ_z
            std = torch.ones((n, 1), dtype=torch.float32)
        elif snr_db is None:
            std = torch.full((n, 1), AWGNChannel(config.snr_db).noise_std_per_axis, dtype=torch.float32)
        else:
            std = torch.sqrt(10.0 ** (-snr_db.detach().cpu().to(torch.float64) / 10.0) / 2.0).to(
                torch.float32
            )
        if self.policy.observe_snr and snr_db is None:
            snr_db = torch.full((n, 1), float(config.snr_db), device=self.device)
        return g.to(self.device), snr_db, std.to(self.device)

    def start_state(self, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Positions and ξ at the start of episodes with treasures ``g``."""
        n = g.shape[0]
        px = torch.full((n,), float(self.config.start[0]), device=self.device)
        py = torch.full((n,), float(self.config.start[1]), device=self.device)
        xi = rules.context_bit(
            rules.linf(g[:, 0] - px, g[:, 1] - py, xp=torch), self.config.k, self.config.context
        )
        return px, py, xi

    def new_rollout(self) -> Rollout:
        """A batch of fresh episodes."""
        n = self.options.batch_size
        g, snr_db, std = self.draw_episodes(n)
        px, py, xi = self.start_state(g)
        hid = self.policy.initial_hidden(n)
        t = torch.zeros(n, dtype=torch.long, device=self.device)
        return Rollout(g, px, py, xi, t, hid.b1, hid.b2, snr_db, std, self.block_gains(n))

    def block_gains(self, n: int) -> torch.Tensor | None:
        """``n`` new episodes' block-fading gains ``(n, 2)`` (None for another channel)."""
        if self.channel.fading != "block":
            return None
        gains = fading_gains(self.channel, 1, n, self.generator)
        assert gains is not None
        return gains[0].to(self.device)

    def draw_step(
        self, std: torch.Tensor, block: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """One step's realisation entry of the batch (the noise z ``(B, 2)`` or a mask ``(B, bits)``) and its
        fading gains ``(B, 2)`` (the episodes' block gains, or this step's; None without fading).

        :param std: σ_z/√2 per row ``(B, 1)``. :param block: the rollout's block gains.
        """
        n = std.shape[0]
        if not self.channel.bits and self.channel.fading is None:  # AWGN: as before channels were named
            return std * torch.randn((n, 2), generator=self.generator).to(self.device), None
        eps = torch.randn((n, self.channel.normals_per_step), generator=self.generator).to(self.device)
        z = observed_realisation(self.channel, eps, std)
        if self.channel.fading == "fast":
            gains = fading_gains(self.channel, 1, n, self.generator)
            assert gains is not None
            return z, gains[0].to(self.device)
        return z, block

    def features(self, r: Rollout) -> torch.Tensor:
        """:func:`value_features` of a rollout state."""
        return value_features(self.policy, self.config, r.px, r.py, r.g, r.xi, r.t, r.b1, r.b2, r.snr_db)

    # -- one update -----------------------------------------------------------------------------------
    def window(self, train_actors: bool) -> dict[str, Any]:
        """Play one window of ``horizon`` steps from the current rollout; with ``train_actors`` take the
        actors' gradient step on the window's objective. Returns the critic's training data and statistics.
        """
        opts, config, policy = self.options, self.config, self.policy
        k, n, h = float(config.k), opts.batch_size, opts.horizon
        r = self.rollout
        g, px, py, xi, t, b1, b2, snr, std = r.g, r.px, r.py, r.xi, r.t, r.b1, r.b2, r.snr_db, r.noise_std
        block = r.h
        disc = torch.ones(n, device=self.device)
        objective = torch.zeros((), device=self.device)
        states, rewards, dones = [], [], []
        arrived_n = failed_n = 0
        with torch.set_grad_enabled(train_actors):
            for _ in range(h):
                states.append(value_features(policy, config, px, py, g, xi, t, b1, b2, snr).detach())
                z, gains = self.draw_step(std, block)
                px_new, py_new, reward, terminated, dist_inf, b1, b2 = game_step(
                    policy, config, px, py, g, xi, b1, b2, z, snr, gains
                )
                objective = objective + (disc * reward).sum()
                t = t + 1
                done = terminated | (t >= config.steps_max)
                arrived_n += int(terminated.sum())
                failed_n += int((done & ~terminated).sum())
                rewards.append(reward.detach())
                dones.append(done)
                disc = torch.where(done, torch.ones_like(disc), disc * opts.gamma)
                xi = rules.context_bit(dist_inf.detach(), k, config.context)
                px, py = px_new, py_new
                if bool(done.any()):  # ended episodes make way for new ones (SHAC's style)
                    rows = torch.nonzero(done).squeeze(1)
                    g_new, snr_new, std_new = self.draw_episodes(int(rows.numel()))
                    px0, py0, xi0 = self.start_state(g_new)
                    g = g.index_put((rows,), g_new)
                    px, py = px.index_put((rows,), px0), py.index_put((rows,), py0)
                    xi = xi.index_put((rows,), xi0)
                    t = t.index_put((rows,), torch.zeros_like(rows))
                    keep = (~done).to(b1.dtype).unsqueeze(1)
                    b1, b2 = b1 * keep, b2 * keep
                    std = std.index_put((rows,), std_new)
                    if block is not None:
                        block_new = self.block_gains(int(rows.numel()))
                        assert block_new is not None
                        block = block.index_put((rows,), block_new)
                    if snr is not None:
                        assert snr_new is not None
                        snr = snr.index_put((rows,), snr_new)
            if opts.memory_gradient:
                end_features = value_features(policy, config, px, py, g, xi, t, b1, b2, snr)
            else:
                end_features = value_features(policy, config, px, py, g, xi, t, b1.detach(), b2.detach(), snr)
            # Rows that ended on the last step hold a new episode's start: its value does not depend on θ.
            objective = objective + opts.gamma * (disc * self.value_target(end_features)).sum()
            objective = objective / (n * h)
        grad_norm = float("nan")
        if train_actors:
            self.actor_optimizer.zero_grad(set_to_none=True)
            (-objective).backward()
            grad_norm = float(torch.nn.utils.clip_grad_norm_(self.actor_params, opts.max_grad_norm))
            self.actor_optimizer.step()
            for online, averaged in self.actor_pairs():
                _polyak(online, averaged, opts.actor_tau)
        self.rollout = Rollout(
            g.detach(),
            px.detach(),
            py.detach(),
            xi.detach(),
            t.detach(),
            b1.detach(),
            b2.detach(),
            None if snr is None else snr.detach(),
            std.detach(),
            None if block is None else block.detach(),
        )
        return {
            "states": torch.stack(states),  # (h, B, F)
            "end": end_features.detach(),  # (B, F)
            "rewards": torch.stack(rewards),  # (h, B)
            "dones": torch.stack(dones),  # (h, B)
            "objective": float(objective.detach()),
            "grad_norm": grad_norm,
            "arrived": arrived_n,
            "failed": failed_n,
        }

    def train_critic(self, data: dict[str, Any]) -> dict[str, float]:
        """Regress the value net on the window's TD(λ) targets (computed once, with the target net)."""
        opts = self.options
        states, rewards, dones = data["states"], data["rewards"], data["dones"]
        h, n, width = states.shape
        with torch.no_grad():
            values = self.value_target(torch.cat((states.reshape(h * n, width), data["end"]))).reshape(
                h + 1, n
            )
            targets = td_lambda_targets(rewards, values, dones, opts.gamma, opts.lam).reshape(h * n)
            before = float(((self.value(states.reshape(h * n, width)) - targets) ** 2).mean())
        x = states.reshape(h * n, width)
        size = math.ceil(h * n / opts.critic_minibatches)
        loss = torch.zeros(())
        for _ in range(opts.critic_iterations):
            order = torch.randperm(h * n, generator=self.generator).to(self.device)
            for start in range(0, h * n, size):
                idx = order[start : start + size]
                loss = ((self.value(x[idx]) - targets[idx]) ** 2).mean()
                self.critic_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.value.parameters(), opts.max_grad_norm)
                self.critic_optimizer.step()
        _polyak(self.value, self.value_target, opts.value_tau)
        return {
            "value_loss": before,
            "value_loss_last": float(loss.detach()),
            "target_mean": float(targets.mean()),
        }

    def step(self) -> dict[str, Any]:
        """One SHAC update (number :attr:`update`): the actors' window step (after the critic warm-up),
        then the critic's regression on the same window."""
        opts = self.options
        train_actors = self.update >= opts.critic_warmup
        lr = opts.learning_rate_at(self.update)
        for group in self.actor_optimizer.param_groups:
            group["lr"] = lr
        data = self.window(train_actors)
        critic = self.train_critic(data)
        self.update += 1
        ended = data["arrived"] + data["failed"]
        return {
            "updates": self.update,
            "objective": data["objective"],
            "window_reward": float(data["rewards"].mean()),
            "episodes_ended": ended,
            "p_fail_batch": data["failed"] / ended if ended else float("nan"),
            "learning_rate": lr if train_actors else 0.0,
            "grad_norm": data["grad_norm"],
            **critic,
        }

    # -- deployment and checkpoints -------------------------------------------------------------------
    def deploy(self) -> None:
        """Write the deployed actors (:attr:`ShacOptions.deploy`) into both the online and target actors."""
        for online, averaged in self.actor_pairs():
            if self.options.deploy == "averaged":
                online.load_state_dict(averaged.state_dict())
            else:
                averaged.load_state_dict(online.state_dict())

    def state(self) -> dict[str, Any]:
        """Everything a resumed run needs to continue bit for bit."""
        return {
            "kind": "shac",
            "options": asdict(self.options),
            "policy": self.policy.state_dict(),
            "value": self.value.state_dict(),
            "value_target": self.value_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "rollout": self.rollout.tensors(),
            "update": self.update,
            "seconds": self.seconds,
        }

    def load(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state`'s dictionary (a checkpoint)."""
        self.policy.load_state_dict(state["policy"])
        self.value.load_state_dict(state["value"])
        self.value_target.load_state_dict(state["value_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.generator.set_state(state["generator"])
        self.rollout = Rollout(**state["rollout"])  # a checkpoint from before ``h`` existed has none
        self.update, self.seconds = int(state["update"]), float(state["seconds"])

    def averaged_copy(self) -> RMADDPGPolicy:
        """A copy of the policy whose online actors are the averaged ones (to evaluate them)."""
        other = copy.deepcopy(self.policy)
        other.guide_net.load_state_dict(self.policy.guide_target.state_dict())
        other.scout_net.load_state_dict(self.policy.scout_target.state_dict())
        return other


def save_checkpoint(path: Path, run: Shac) -> None:
    """Write SHAC's resumable state atomically (a crash never leaves a truncated file)."""
    from effcomm.io import atomic_write_bytes

    buffer = io.BytesIO()
    torch.save(run.state(), buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a SHAC checkpoint. :param path: the file. :raises ValueError: unreadable or foreign."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad checkpoint
        raise ValueError(f"{path}: not a readable SHAC checkpoint ({type(exc).__name__})") from None
    if not isinstance(state, dict) or state.get("kind") != "shac":
        raise ValueError(f"{path}: not a SHAC checkpoint")
    return state


def save_value(path: Path, run: Shac) -> None:
    """Write the value nets, SHAC's options and the averaged actors beside the run's model
    (``shac_value.pt``), atomically; call it before :meth:`Shac.deploy` (which overwrites one set)."""
    from effcomm.io import atomic_write_bytes

    buffer = io.BytesIO()
    torch.save(
        {
            "options": asdict(run.options),
            "input_dim": value_input_dim(run.policy),
            "value": run.value.state_dict(),
            "value_target": run.value_target.state_dict(),
            "averaged_guide": run.policy.guide_target.state_dict(),
            "averaged_scout": run.policy.scout_target.state_dict(),
            "update": run.update,
        },
        buffer,
    )
    atomic_write_bytes(path, buffer.getvalue())


def shac(
    policy: RMADDPGPolicy,
    config: GuideScoutConfig,
    options: ShacOptions,
    seed: int,
    log: Callable[[int, dict[str, Any], Shac], None] | None = None,
    log_every: int = 50,
    checkpoint: Path | None = None,
    max_updates: int | None = None,
    on_update: Callable[[int, dict[str, Any]], None] | None = None,
    value_path: Path | None = None,
) -> dict[str, Any]:
    """Train the guide and scout of ``policy`` with SHAC (module docstring); deploy the chosen actors.

    With ``checkpoint``, the whole state (policy, value nets, optimizers, generator, the batch's rollout,
    update count) is written there atomically every ``log_every`` updates, before ``log`` is called, and a
    checkpoint already there is continued exactly where it stopped (the same updates as an uninterrupted
    run); it is removed when SHAC is complete.

    :param policy: the R-MADDPG policy (its actors and target actors are modified; its critic is not).
    :param config: the game. :param options: see :class:`ShacOptions`.
    :param seed: seed of SHAC's generator and of the value net's initialisation.
    :param log: called as ``log(update, summary, run)`` every ``log_every`` updates and at the end (before
        the deployment, so it can evaluate both actor sets).
    :param log_every: updates between checkpoints and calls of ``log``.
    :param checkpoint: where to keep the resumable state (None: nowhere).
    :param max_updates: stop after this many updates (a budget; the schedules stay those of all updates).
    :param on_update: called as ``on_update(update, summary)`` after every update (monitoring).
    :param value_path: where to write the final value nets (:func:`save_value`; None: nowhere).
    :return: the last update's summary with ``seconds`` and ``resumed_at``.
    """
    run = Shac(policy, config, options, seed)
    if checkpoint is not None and checkpoint.is_file():
        run.load(load_checkpoint(checkpoint))
    first = run.update
    start = time.perf_counter() - run.seconds
    total = options.updates if max_updates is None else min(max_updates, options.updates)
    policy.set_training_mode(True)
    summary: dict[str, Any] = {"updates": first, "resumed_at": first}
    while run.update < total:
        summary = run.step()
        run.seconds = round(time.perf_counter() - start, 1)
        summary.update(resumed_at=first, seconds=run.seconds)
        if on_update is not None:
            on_update(run.update, summary)
        if run.update % log_every == 0 or run.update == total:
            if checkpoint is not None and run.update < total:
                save_checkpoint(checkpoint, run)
            if log is not None:
                log(run.update, summary, run)
    if total == first and log is not None and total > 0:
        log(run.update, summary, run)
    if value_path is not None:
        save_value(value_path, run)
    run.deploy()
    policy.set_training_mode(False)
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)
    return summary


def export_averaged(run_dir: Path, out: Path) -> Path:
    """Write the run's ``final_model.zip`` with the averaged actors of its ``shac_value.pt`` in place of
    the deployed ones (online and target actors alike), to evaluate the other choice of ``deploy``.

    :param run_dir: a run folder with ``final_model.zip`` and ``shac_value.pt``. :param out: the new zip.
    :raises ValueError: a missing or foreign file.
    """
    from agents.callbacks import save_atomic
    from agents.loading import load_rmaddpg

    value = Path(run_dir) / "shac_value.pt"
    try:
        state = torch.load(value, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad file
        raise ValueError(f"{value}: not a readable shac_value.pt ({type(exc).__name__})") from None
    if not isinstance(state, dict) or not {"averaged_guide", "averaged_scout"} <= set(state):
        raise ValueError(f"{value}: holds no averaged actors")
    model = load_rmaddpg(Path(run_dir) / "final_model.zip")
    policy = model.policy
    for net in (policy.guide_net, policy.guide_target):
        net.load_state_dict(state["averaged_guide"])
    for net in (policy.scout_net, policy.scout_target):
        net.load_state_dict(state["averaged_scout"])
    return save_atomic(model, out)


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.rmaddpg.shac averaged RUN_DIR OUT.zip``: :func:`export_averaged`."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="agents.rmaddpg.shac", description="SHAC run folders")
    sub = parser.add_subparsers(dest="command", required=True)
    averaged = sub.add_parser("averaged", help="the run's model with its averaged actors deployed")
    averaged.add_argument("run_dir", type=Path)
    averaged.add_argument("out", type=Path)
    args = parser.parse_args(argv)
    try:
        print(export_averaged(args.run_dir, args.out))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
