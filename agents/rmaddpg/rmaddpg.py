"""R-MADDPG (paper Sec. IV-B) as a Stable-Baselines3 off-policy algorithm.

One training iteration:

1. *Rollout* (:meth:`RMADDPG.collect_rollouts`): for every parallel episode the guide sends
   ``m = π_θ1(o₁, b₁) + w``, the message goes through the channel with the environment's noise ε, the
   scout steps ``a = π_θ2(m̂, p, ξ, b₂) + w`` (Eq. 14, ``w ~ N(0, e^(−episode/ν))``), and the critic's memory
   advances ``h ← GRU_φ(s, m, a, h)``; the transition is stored with (b₁, b₂, h) before and after the step.
2. *Critic* (Eq. 12, standard TD sign): ``y = r + γ(1 − done)·Q_φ⁻(s', m̄', ā', h')`` with
   ``m̄' = π_θ1⁻(o₁', b₁')``, ``ā' = π_θ2⁻(m̄' + z', p', ξ', b₂')`` (``z'`` from the next step's ε); minimize
   ``(Q_φ(s, m, a, h) − y)²``.
3. *Actors* (Eq. 13): maximize ``Q_φ(s, m̃, ã, h)`` with ``m̃ = π_θ1(o₁, b₁)`` and
   ``ã = π_θ2(P(m̃) + z, p, ξ, b₂)`` — the critic's gradient reaches θ1 both through its message input and
   through the scout's action via the differentiable channel.
4. Soft update of the three target networks, ``θ⁻ ← τθ + (1 − τ)θ⁻``.

Options beyond the paper, all off by default: TD3's clipped double-Q (``policy_kwargs`` ``n_critics: 2``:
the target takes the smaller target critic, both critics regress on it), target-policy smoothing and
delayed actor updates (``target_policy_noise``, ``policy_delay``), and R2D2-style sequence replay with
burn-in and back-propagation through time (``sequence_length``, ``burn_in``; :mod:`agents.rmaddpg.
sequences`).

On every channel of :mod:`effcomm.channel` the same steps run with that channel's realisation in place of
ε (the gain h too on Rayleigh; the flip or erasure mask on a binary channel, whose message is ``bits``
reals) through the policy's channel layer, ``Channel.apply(m, realisation, xp=torch)``
(:mod:`agents.rmaddpg.policies`); the replay buffer stores the realisation keys the observation has.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.utils import should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from agents.rmaddpg.buffers import RecurrentReplayBuffer, RecurrentReplaySamples, split_memories
from agents.rmaddpg.policies import Hidden, RMADDPGPolicy, noise_sigma
from agents.rmaddpg.sequences import first_memories, flat_obs, unroll

SelfRMADDPG = TypeVar("SelfRMADDPG", bound="RMADDPG")


#: The parts of the game a trained policy is specific to (checked against the env it is used on).
WORLD_KEYS = ("height", "width", "k", "context")


def config_channel_spec(config: Any) -> dict[str, Any]:
    """The :func:`~effcomm.torch_channel.channel_spec` of a game config's channel (what a policy stores).

    :param config: a :class:`~effcomm.envs.config.GuideScoutConfig`.
    """
    from effcomm.channel import make_channel
    from effcomm.torch_channel import channel_spec

    return channel_spec(make_channel(config))


def check_world(world: Any, config: Any, what: str) -> None:
    """One-line ``ValueError`` if a policy's world (H, W, k, context) or channel differs from the game's
    config. The channel's name, fading, CSI and bits must agree; its SNR and ``pb`` may differ (operating
    points: the environment applies the channel). A policy without a stored channel is an AWGN policy.

    :param world: a mapping or object with (some of) :data:`WORLD_KEYS` and ``channel`` (the policy's
        kwargs, where an absent ``channel`` is not checked, or the policy, whose ``channel_spec`` is).
    :param config: the env's :class:`~effcomm.envs.config.GuideScoutConfig`.
    :param what: how to name the policy in the message.
    """
    from effcomm.torch_channel import channel_from_spec, channel_spec, same_channel

    get = world.get if isinstance(world, dict) else (lambda key, default=None: getattr(world, key, default))
    mine = world.get("channel") if isinstance(world, dict) else getattr(world, "channel_spec", None)
    if mine is not None or not isinstance(world, dict):
        ours = channel_spec(channel_from_spec(mine))
        theirs = config_channel_spec(config)
        if same_channel(ours, theirs):
            raise ValueError(
                f"{what} was trained on the {channel_from_spec(ours).describe()} channel, the env's is "
                f"{channel_from_spec(theirs).describe()}"
            )
    diffs = []
    for key in WORLD_KEYS:
        mine, theirs = get(key, None), getattr(config, key)
        if mine is not None and (
            bool(mine) != bool(theirs) if key == "context" else float(mine) != float(theirs)
        ):
            diffs.append(f"{key} {mine!r} vs {theirs!r}")
    if diffs:
        raise ValueError(f"{what} was built for another world than the env's: {', '.join(diffs)}")


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


class RMADDPG(OffPolicyAlgorithm):
    """Recurrent multi-agent DDPG for the guide–scout game, with a differentiable channel.

    :param policy: ``"MultiInputPolicy"`` (= :class:`~agents.rmaddpg.policies.RMADDPGPolicy`) or a class.
    :param env: a VecEnv (e.g. :class:`effcomm.envs.vec_env.GuideScoutVecEnv`) or env id; its ``config``
        (world, k, SNR, context) fills the policy's keyword arguments that are not given.
    :param learning_rate: Adam step size of actors and critic (Table I: 1e-3), or a schedule.
    :param buffer_size: replay capacity in transitions.
    :param learning_starts: env steps collected before the first update.
    :param batch_size: mini-batch size (Table I: 1024).
    :param tau: soft-update coefficient τ (Table I: 0.05).
    :param gamma: discount γ (Table I: 0.99).
    :param train_freq: update every ``train_freq`` vector steps.
    :param gradient_steps: updates per rollout.
    :param noise_decay: ν of Eq. (14), in episodes (Table I: 1500): ``w ~ N(0, e^(−episode/ν))``.
    :param noise_scale: multiplies the noise standard deviation (1: the paper).
    :param noise_min: floor on the noise standard deviation (0: the paper).
    :param policy_delay: update the actors every ``policy_delay`` critic updates (1: the paper).
    :param max_grad_norm: clip gradient norms (None: the paper, no clipping).
    :param actor_start: critic-only updates before the actors are first updated (0: the paper; a warm
        started run lets its new critic learn the pre-trained actors' values first).
    :param target_policy_noise: std of TD3's target-policy smoothing noise added to the target actors'
        message and step in Eq. (12)'s target (0: the paper).
    :param target_noise_clip: TD3's clip of that noise.
    :param sequence_length: 0 (the paper): replay single transitions with their stored memories. L > 0:
        replay windows of ``burn_in + L`` consecutive steps, ``batch_size // L`` windows an update (so about
        ``batch_size`` transitions enter each loss), with back-propagation through the last L steps.
    :param burn_in: steps at the start of each window run without gradient to refresh the stored memories
        (needs ``sequence_length > 0``).
    :param replay_buffer_class: defaults to :class:`~agents.rmaddpg.buffers.RecurrentReplayBuffer`.
    :param replay_buffer_kwargs: its keyword arguments (``hidden_size`` is filled from the policy).
    :param policy_kwargs: keyword arguments of the policy.
    :param stats_window_size: episodes averaged in the rollout logs.
    :param tensorboard_log: TensorBoard log folder.
    :param verbose: 0, 1 or 2.
    :param seed: seed of torch, numpy, the env stream and the exploration noise.
    :param device: torch device (the networks are tiny: ``"cpu"``).
    :param _init_setup_model: build the networks at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MultiInputPolicy": RMADDPGPolicy,
        "RMADDPGPolicy": RMADDPGPolicy,
    }
    policy: RMADDPGPolicy
    replay_buffer: RecurrentReplayBuffer  # type: ignore[assignment]
    algorithm_name = "RMADDPG"

    def __init__(
        self,
        policy: str | type[RMADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 10_000,
        batch_size: int = 1024,
        tau: float = 0.05,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 2,
        noise_decay: float = 1500.0,
        noise_scale: float = 1.0,
        noise_min: float = 0.0,
        policy_delay: int = 1,
        max_grad_norm: float | None = None,
        actor_start: int = 0,
        target_policy_noise: float = 0.0,
        target_noise_clip: float = 0.5,
        sequence_length: int = 0,
        burn_in: int = 0,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class or RecurrentReplayBuffer,  # type: ignore[arg-type]
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            support_multi_env=True,
            supported_action_spaces=(spaces.Box,),
        )
        self.noise_decay = noise_decay
        self.noise_scale = noise_scale
        self.noise_min = noise_min
        self.policy_delay = policy_delay
        self.max_grad_norm = max_grad_norm
        self.actor_start = actor_start
        self.target_policy_noise = target_policy_noise
        self.target_noise_clip = target_noise_clip
        self.sequence_length = sequence_length
        self.burn_in = burn_in
        self._noise_rng: np.random.Generator | None = None
        self._hidden: Hidden | None = None
        self._last_sigma = float("nan")
        self.algorithm_name = type(self).algorithm_name  # saved in the zip's data (checked by the loader)
        self.validate()
        if _init_setup_model:
            self._setup_model()

    def validate(self) -> None:
        """Refuse inconsistent hyperparameters with a one-line ``ValueError`` (before any training)."""
        lr = self.learning_rate
        positive = isinstance(lr, int | float) and lr > 0
        _check(callable(lr) or positive, f"learning_rate must be > 0, got {lr!r}")
        _check(0.0 <= self.gamma <= 1.0, f"gamma must be within [0, 1], got {self.gamma!r}")
        _check(0.0 < self.tau <= 1.0, f"tau must be within (0, 1], got {self.tau!r}")
        integers = (
            ("batch_size", 1),
            ("buffer_size", 1),
            ("learning_starts", 0),
            ("actor_start", 0),
            ("sequence_length", 0),
            ("burn_in", 0),
        )
        for name, low in integers:
            value = getattr(self, name)
            ok = isinstance(value, int | np.integer) and not isinstance(value, bool) and bool(value >= low)
            _check(ok, f"{name} must be an integer >= {low}, got {value!r}")
        _check(self.gradient_steps >= -1, f"gradient_steps must be >= -1, got {self.gradient_steps!r}")
        _check(self.noise_decay > 0, f"noise_decay (ν) must be > 0, got {self.noise_decay!r}")
        _check(self.noise_scale >= 0, f"noise_scale must be >= 0, got {self.noise_scale!r}")
        _check(self.noise_min >= 0, f"noise_min must be >= 0, got {self.noise_min!r}")
        _check(int(self.policy_delay) >= 1, f"policy_delay must be >= 1, got {self.policy_delay!r}")
        _check(
            self.target_policy_noise >= 0,
            f"target_policy_noise must be >= 0, got {self.target_policy_noise!r}",
        )
        _check(self.target_noise_clip > 0, f"target_noise_clip must be > 0, got {self.target_noise_clip!r}")
        _check(
            self.max_grad_norm is None or self.max_grad_norm > 0,
            f"max_grad_norm must be > 0 or None, got {self.max_grad_norm!r}",
        )
        _check(
            self.burn_in == 0 or self.sequence_length > 0,
            f"burn_in {self.burn_in} needs sequence replay (sequence_length > 0)",
        )
        window = self.burn_in + self.sequence_length
        if self.sequence_length and self.env is not None:
            enough = self.learning_starts >= window * self.env.num_envs
            _check(
                enough,
                f"learning_starts {self.learning_starts} is fewer than one window per env "
                f"(burn_in + sequence_length = {window} steps × {self.env.num_envs} envs)",
            )

    # -- set-up ----------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        """Fill the policy's world arguments and, on a channel other than AWGN, its ``channel`` (the
        config's :func:`~effcomm.torch_channel.channel_spec`, saved with the checkpoint) from the env's
        config (refusing a checkpoint or explicit ``policy_kwargs`` whose world or channel differs), build
        buffer and networks. The SNR is not a policy argument: the environment owns the channel and hands
        its realisation to the policy."""
        self.policy_kwargs.pop("snr_db", None)  # stored by checkpoints from before the env owned σ_z
        if self.env is not None:
            try:
                config = self.env.get_attr("config")[0]
            except AttributeError:
                config = None
            if config is not None:
                check_world(self.policy_kwargs, config, "the model")
                for key in WORLD_KEYS:
                    self.policy_kwargs.setdefault(key, getattr(config, key))
                if getattr(config, "channel", "awgn") != "awgn":  # an AWGN policy's kwargs stay as they were
                    self.policy_kwargs.setdefault("channel", config_channel_spec(config))
        self.replay_buffer_kwargs.setdefault("hidden_size", self.policy_kwargs.get("gru_size", 64))
        self.replay_buffer_kwargs.setdefault("n_critics", self.policy_kwargs.get("n_critics", 1))
        buffer_class = self.replay_buffer_class
        if isinstance(buffer_class, type) and issubclass(buffer_class, RecurrentReplayBuffer):
            from effcomm.torch_channel import channel_from_spec

            key = channel_from_spec(self.policy_kwargs.get("channel")).realisation_key
            self.replay_buffer_kwargs.setdefault("realisation_key", key)
        super()._setup_model()
        self._create_aliases()
        if self._noise_rng is None:
            self._noise_rng = np.random.default_rng(self.seed)

    def _create_aliases(self) -> None:
        p = self.policy
        self.guide, self.scout, self.critic = p.guide_net, p.scout_net, p.critic_net
        self.actor_optimizer, self.critic_optimizer = p.actor_optimizer, p.critic_optimizer
        self._actor_params: list[torch.Tensor] = [*self.guide.parameters(), *self.scout.parameters()]
        self._critic_params: list[torch.Tensor] = [q for net in p.critics() for q in net.parameters()]
        self._online_params: list[torch.Tensor] = [q for net, _ in p.target_pairs() for q in net.parameters()]
        self._target_params: list[torch.Tensor] = [q for _, net in p.target_pairs() for q in net.parameters()]

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "guide",
            "scout",
            "critic",
            "actor_optimizer",
            "critic_optimizer",
            "_actor_params",
            "_critic_params",
            "_online_params",
            "_target_params",
            "_hidden",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        resets = reset_num_timesteps or self._last_obs is None
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        assert self.env is not None
        if resets or self._hidden is None or self._hidden.b1.shape[0] != self.env.num_envs:
            self._hidden = self.policy.initial_hidden(self.env.num_envs)
        return out

    # -- exploration -----------------------------------------------------------------------------
    def exploration_sigma(self) -> float:
        """Standard deviation of the noise of Eq. (14) after ``self._episode_num`` training episodes."""
        return max(noise_sigma(self._episode_num, self.noise_decay, self.noise_scale), self.noise_min)

    # -- rollouts --------------------------------------------------------------------------------
    def collect_rollouts(  # type: ignore[override]
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: RecurrentReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """Step the envs with the joint actor plus the noise of Eq. (14), storing memories with each
        transition. ``action_noise`` must be None (exploration is built in)."""
        assert action_noise is None, "RMADDPG has its own exploration noise (Eq. 14)"
        assert self._hidden is not None and self._last_obs is not None and self._noise_rng is not None
        self.policy.set_training_mode(False)
        num_collected_steps, num_collected_episodes = 0, 0
        callback.on_rollout_start()
        policy = self.policy
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            obs = policy._obs_tensors(self._last_obs)  # type: ignore[arg-type]
            hid = self._hidden
            sigma = self.exploration_sigma()
            self._last_sigma = sigma
            with torch.no_grad():
                action, b1, b2 = policy.joint_actor(
                    obs, hid.b1, hid.b2, sigma=sigma, generator=self._noise_rng
                )
                _, h = policy.critic(obs, action, hid.h)
            actions = action.cpu().numpy()
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += env.num_envs
            num_collected_steps += 1

            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, False)
            self._update_info_buffer(infos, dones)

            next_obs = new_obs
            if dones.any():
                next_obs = {key: value.copy() for key, value in new_obs.items()}  # type: ignore[union-attr]
                for i in np.flatnonzero(dones):
                    terminal = infos[i]["terminal_observation"]
                    for key in next_obs:
                        next_obs[key][i] = terminal[key]
            replay_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                next_obs,  # type: ignore[arg-type]
                actions,
                rewards,
                dones,
                infos,
                hidden=torch.cat(tuple(hid), dim=1).cpu().numpy(),
                next_hidden=torch.cat((b1, b2, h), dim=1).cpu().numpy(),
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            keep = torch.as_tensor(~dones, dtype=torch.float32, device=b1.device).unsqueeze(1)
            self._hidden = Hidden(b1 * keep, b2 * keep, h * keep)
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            for _ in range(int(dones.sum())):
                num_collected_episodes += 1
                self._episode_num += 1
                if log_interval is not None and self._episode_num % log_interval == 0:
                    self.dump_logs()
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, True)

    # -- updates ---------------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        """``gradient_steps`` critic (Eq. 12) and actor (Eq. 13) updates with soft target updates.

        The actors (and, as in TD3, the targets) are updated every ``policy_delay`` critic updates once
        ``actor_start`` critic updates are done. With ``sequence_length > 0`` each update replays windows
        (:meth:`sequence_losses`) instead of single transitions.

        :param gradient_steps: number of mini-batch updates.
        :param batch_size: mini-batch size.
        """
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate([self.actor_optimizer, self.critic_optimizer])
        critic_losses, actor_losses, q_values = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            actor_turn = self._n_updates > self.actor_start and self._n_updates % self.policy_delay == 0
            if self.sequence_length:
                window = self.burn_in + self.sequence_length
                d = self.replay_buffer.sample_sequences(max(batch_size // self.sequence_length, 1), window)
                q, critic_loss, actor_loss_fn = self.sequence_losses(d)
            else:
                d = self.replay_buffer.sample(batch_size)
                b1, b2, h = split_memories(d.hidden)
                q, critic_loss = self.critic_loss(d, h)
                actor_loss_fn = partial(self.actor_loss, d.obs, b1, b2, h)
            self.critic_optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()
            if self.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(self._critic_params, self.max_grad_norm)
            self.critic_optimizer.step()
            critic_losses.append(critic_loss.detach())
            q_values.append(q.detach()[..., 0].mean())

            if actor_turn:
                actor_loss = actor_loss_fn()
                self.actor_optimizer.zero_grad(set_to_none=True)
                actor_loss.backward(inputs=self._actor_params)
                if self.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(self._actor_params, self.max_grad_norm)
                self.actor_optimizer.step()
                actor_losses.append(actor_loss.detach())
                with torch.no_grad():
                    torch._foreach_lerp_(self._target_params, self._online_params, self.tau)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", torch.stack(critic_losses).mean().item())
        self.logger.record("train/q_mean", torch.stack(q_values).mean().item())
        if actor_losses:
            self.logger.record("train/actor_loss", torch.stack(actor_losses).mean().item())
        self.logger.record("train/exploration_sigma", self._last_sigma)
        self.logger.record("train/episodes", self._episode_num)

    def critic_target(self, d: RecurrentReplaySamples) -> torch.Tensor:
        """Eq. (12)'s target ``y = r + γ(1 − done)·Q_φ⁻(s', m̄', ā', h')`` with the target actors (and TD3's
        smoothing noise when ``target_policy_noise > 0``). :param d: the mini-batch."""
        nb1, nb2, nh = split_memories(d.next_hidden)
        policy = self.policy
        with torch.no_grad():
            next_obs = d.next_obs
            next_action, _, _ = policy.joint_actor(
                next_obs, nb1, nb2, target=True, smoothing=(self.target_policy_noise, self.target_noise_clip)
            )
            return d.rewards + self.gamma * (1.0 - d.dones) * self.target_value(next_obs, next_action, nh)

    def target_value(
        self, obs: dict[str, torch.Tensor], action: torch.Tensor, h: torch.Tensor
    ) -> torch.Tensor:
        """``Q_φ⁻(s', m̄', ā', h')``: the target critic's value ``(n,)``; with twin critics the smaller of
        the two (TD3's clipped double-Q). :param obs: next observations. :param action: the target
        actors' joint action. :param h: the target critics' memories."""
        values, _ = self.policy.critic_values(obs, action, h, target=True)
        return values.min(dim=1).values

    def regression(self, q: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Eq. (12)'s loss: ``(Q_φ − y)²`` averaged, summed over the critics.

        :param q: ``(..., C)`` every critic's values. :param y: ``(...)`` the targets.
        """
        loss = F.mse_loss(q[..., 0], y)
        for c in range(1, q.shape[-1]):
            loss = loss + F.mse_loss(q[..., c], y)
        return loss

    def critic_loss(self, d: RecurrentReplaySamples, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q_φ(s, m, a, h), (Q_φ − y)²)`` of Eq. (12) on the stored actions; values ``(n, C)``.

        :param d: the mini-batch. :param h: the stored critic memories ``(n, C·G)``.
        """
        y = self.critic_target(d)
        obs = d.obs
        q, _ = self.policy.critic_values(obs, d.actions, h)
        return q, self.regression(q, y)

    def sequence_losses(
        self, d: RecurrentReplaySamples
    ) -> tuple[torch.Tensor, torch.Tensor, Callable[[], torch.Tensor]]:
        """Eqs. (12)–(13) on replayed windows (R2D2-style; choices in :mod:`agents.rmaddpg.sequences`).

        Every network starts from the memories stored at the window's first step; the first ``burn_in``
        steps refresh them without gradient; the losses average over the last ``sequence_length`` steps.

        :param d: windows ``(T, B, ·)`` from ``sample_sequences``.
        :return: the critics' values ``(L, B, C)``, the critics' loss and a function computing the actors'
            loss (back-propagated through the L steps), called only on the actors' turn.
        """
        policy = self.policy
        burn, total = self.burn_in, self.burn_in + self.sequence_length
        segment = range(burn, total)
        with torch.no_grad():
            start = first_memories(d)
            if burn:
                start = Hidden(*(m[-1] for m in unroll(policy, d, start, range(burn)).after))
            targets = unroll(policy, d, first_memories(d), range(total), target=True).after
            tb1, tb2, th = (m[burn:].flatten(0, 1) for m in targets)
            next_obs = flat_obs(d, burn, nxt=True)
            next_action, _, _ = policy.joint_actor(
                next_obs, tb1, tb2, target=True, smoothing=(self.target_policy_noise, self.target_noise_clip)
            )
            y = d.rewards[burn:] + self.gamma * (1.0 - d.dones[burn:]) * self.target_value(
                next_obs, next_action, th
            ).reshape(self.sequence_length, -1)
        critics = unroll(policy, d, start, segment, actors=False)
        q = critics.values

        def actor_loss() -> torch.Tensor:
            actors = unroll(policy, d, start, segment, critics=False)
            value, _ = policy.critic_values(
                flat_obs(d, burn),
                actors.actions.flatten(0, 1),
                critics.before.h.detach().flatten(0, 1),
                first_only=True,
            )
            return -value.mean()

        return q, self.regression(q, y), actor_loss

    def actor_loss(
        self,
        obs: dict[str, torch.Tensor],
        b1: torch.Tensor,
        b2: torch.Tensor,
        h: torch.Tensor,
        detach_message: bool = False,
    ) -> torch.Tensor:
        """Eq. (13): ``−Q_φ(s, m̃, ã, h)`` with the joint actor guide → channel(ε) → scout.

        :param obs: mini-batch observations (``guide``, ``scout``, ``noise``).
        :param b1: stored guide memories. :param b2: stored scout memories. :param h: stored critic memories.
        :param detach_message: feed the critic a detached message, so that the guide's gradient comes only
            through the scout's action via the channel (used by the tests).
        """
        action, _, _ = self.policy.joint_actor(obs, b1, b2)
        if detach_message:
            d = self.policy.message_dim
            action = torch.cat((action[:, 0:d].detach(), action[:, d:]), dim=1)
        q, _ = self.policy.critic_values(obs, action, h, first_only=True)
        return -q.mean()

    def learn(
        self: SelfRMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1000,
        tb_log_name: str = "RMADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRMADDPG:
        """SB3's ``learn``; ``log_interval`` counts episodes (32 parallel episodes end often)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
