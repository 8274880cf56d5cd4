"""RecurrentPPO's policy for the turn-taking face: one LSTM memory per role, so the scout never sees g.

sb3-contrib's :class:`~sb3_contrib.common.recurrent.policies.RecurrentActorCriticPolicy` keeps one LSTM
state per sub-env. On the turn-taking face (:mod:`agents.recurrentppo.env`) a sub-env is one game, whose
guide and scout act in turn, so a single LSTM would carry what the guide saw (g) into the scout's turn.
:class:`TurnLstmPolicy` replaces the actor's LSTM by :class:`RoleGatedLSTM`: its state is the pair of the
guide's memory b₁ and the scout's memory b₂ (paper Sec. IV-B), each with its own LSTM cell;

* at the guide's turn only b₁ is updated, from the guide's features (o₁ = (p, g));
* at the scout's turn only b₂ is updated, from the scout's features (o₂ = (m̂, p, ξ)) — the guide's
  columns of the observation are not read (and the env sets them to zero);
* the actor's output is ``(b₁, 0)`` at the guide's turn and ``(0, b₂)`` at the scout's, so the action head
  (shared weights, SB3's ``mlp_extractor.policy_net`` and ``action_net``) sees the acting role's memory only.

The scout's action is therefore a function of the scout's own observations since the episode began and
nothing else (``tests/test_recurrentppo.py`` changes g with everything the scout observes held fixed).
The critic is centralized, as in CTDE: its own LSTM (``enable_critic_lstm``) reads every turn, so its
memory holds g; values are used in training only, never to act. PPO's sequences, episode-start resets and
padding are sb3-contrib's (the state is one ``(1, n, 2·role_lstm_size)`` tensor per sub-env).

Features (:class:`TurnFeatures`, a fixed map of the observation, no parameters): the role flags; for the
guide, p and g scaled to [−1, 1], (g − p)/world and clip((g − p)/k, ±1) (the same features as R-MADDPG's
guide, a function of o₁); for the scout, (Re m̂, Im m̂, p scaled to [−1, 1], ξ); for the critic only,
t / steps_max (the value of a finite-horizon game depends on the steps left; the actors never read it).
"""

from __future__ import annotations

from typing import Any, cast

import torch
from gymnasium import spaces
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from agents.recurrentppo.env import GUIDE_COLUMNS, OBS_DIM, SCOUT_COLUMNS, TIME_COLUMN

#: Columns of the features (:class:`TurnFeatures`).
FLAG_FEATURES = slice(0, 2)
GUIDE_FEATURES = slice(2, 10)
SCOUT_FEATURES = slice(10, 15)
#: Read by the critic only: t / steps_max.
CRITIC_FEATURES = slice(15, 16)
FEATURES_DIM = 16
#: Policy kwargs fixed by the design (a different value would share or drop the roles' memories).
FIXED_KWARGS = (
    "lstm_hidden_size",
    "n_lstm_layers",
    "shared_lstm",
    "enable_critic_lstm",
    "features_extractor_class",
    "features_extractor_kwargs",
)


class TurnFeatures(BaseFeaturesExtractor):
    """The turn observation (:data:`~agents.recurrentppo.env.OBS_DIM` columns, world units) → features.

    :param observation_space: the face's ``Box`` (its bounds give the world size H, W).
    :param k: the scout's maximum step (for the guide's clipped displacement); default ``max(H, W)/16``.
    """

    world: torch.Tensor  # (H, W), a buffer (moves with the module)

    def __init__(self, observation_space: spaces.Box, k: float | None = None) -> None:
        super().__init__(observation_space, FEATURES_DIM)
        if observation_space.shape != (OBS_DIM,):
            raise ValueError(
                f"expected the turn-taking face's ({OBS_DIM},) observations, got {observation_space}"
            )
        world = torch.as_tensor(observation_space.high[GUIDE_COLUMNS][:2], dtype=torch.float32)
        self.register_buffer("world", world)
        self.k = float(k) if k is not None else float(world.max()) / 16.0
        if not self.k > 0:
            raise ValueError(f"k must be > 0, got {k!r}")

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """:param obs: ``(n, OBS_DIM)`` turn observations. :returns: ``(n, FEATURES_DIM)``."""
        flags = obs[:, 0:2]
        guide = obs[:, GUIDE_COLUMNS]
        scout = obs[:, SCOUT_COLUMNS]
        p, g = guide[:, 0:2], guide[:, 2:4]
        d = g - p
        guide_features = (2.0 * p / self.world - 1.0, 2.0 * g / self.world - 1.0, d / self.world)
        return torch.cat(
            (
                flags,
                *guide_features,
                torch.clamp(d / self.k, -1.0, 1.0),
                scout[:, 0:2],
                2.0 * scout[:, 2:4] / self.world - 1.0,
                scout[:, 4:5],
                obs[:, TIME_COLUMN : TIME_COLUMN + 1],
            ),
            dim=1,
        )


def _alternate(is_guide: torch.Tensor, is_scout: torch.Tensor, first_scout: torch.Tensor) -> bool:
    """Whether every row's turns alternate from its first one (rows with neither flag are padding).

    :param is_guide: ``(T, B)``. :param is_scout: ``(T, B)``. :param first_scout: ``(B,)``, row starts
        with the scout's turn.
    """
    even = (torch.arange(is_guide.shape[0], device=is_guide.device) % 2 == 0)[:, None]
    guide_turn = even ^ first_scout[None, :]
    return not bool((is_guide & ~guide_turn).any() or (is_scout & guide_turn).any())


class RoleGatedLSTM(nn.Module):
    """Two LSTMs behind ``nn.LSTM``'s interface (what sb3-contrib's ``_process_sequence`` calls):
    ``forward(x (T, B, FEATURES_DIM), (h, c) each (1, B, 2H)) → (out (T, B, 2H), (h, c))`` where the
    state is (b₁, b₂) and only the acting role's half is read and updated (module docstring). Rows with
    neither flag (sb3-contrib's sequence padding) leave the state unchanged and output zeros.

    Sequences whose turns alternate (guide, scout, guide, … or scout, guide, …; padding allowed) — every
    training sequence of the turn-taking face — run each role's LSTM once over its own turns (the same
    outputs as the step by step loop; as in sb3-contrib's own fast path, the returned state then includes
    the padding).

    :param input_size: feature width (:data:`FEATURES_DIM`). :param role_size: H, each role's memory.
    """

    num_layers = 1

    def __init__(self, input_size: int, role_size: int) -> None:
        super().__init__()
        if input_size != FEATURES_DIM:
            raise ValueError(f"RoleGatedLSTM reads the turn features ({FEATURES_DIM}), got {input_size}")
        self.input_size = input_size
        self.role_size = role_size
        self.hidden_size = 2 * role_size  # the state sb3-contrib stores per sub-env: (b₁, b₂)
        self.guide_lstm = nn.LSTM(GUIDE_FEATURES.stop - GUIDE_FEATURES.start, role_size)
        self.scout_lstm = nn.LSTM(SCOUT_FEATURES.stop - SCOUT_FEATURES.start, role_size)

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """:param x: features ``(T, B, FEATURES_DIM)``. :param state: ``(h, c)``, each ``(1, B, 2H)``."""
        n = self.role_size
        h, c = state
        b1 = (h[:, :, :n].contiguous(), c[:, :, :n].contiguous())
        b2 = (h[:, :, n:].contiguous(), c[:, :, n:].contiguous())
        is_guide, is_scout = x[:, :, 0:1] > 0.5, x[:, :, 1:2] > 0.5
        first_scout = is_scout[0, :, 0]
        if x.shape[0] > 1 and _alternate(is_guide[:, :, 0], is_scout[:, :, 0], first_scout):
            out = x.new_zeros((x.shape[0], x.shape[1], 2 * n))
            h1, c1, h2, c2 = (s.clone() for s in (*b1, *b2))
            for guide_at, rows in (
                (0, torch.nonzero(~first_scout)[:, 0]),
                (1, torch.nonzero(first_scout)[:, 0]),
            ):
                if rows.numel() == 0:
                    continue
                for lstm, at, cols, hid, cell, half, flag in (
                    (self.guide_lstm, guide_at, GUIDE_FEATURES, h1, c1, slice(0, n), is_guide),
                    (self.scout_lstm, 1 - guide_at, SCOUT_FEATURES, h2, c2, slice(n, 2 * n), is_scout),
                ):
                    steps = x[at::2][:, rows, cols]
                    if steps.shape[0] == 0:
                        continue
                    y, (hn, cn) = lstm(steps, (hid[:, rows], cell[:, rows]))
                    out[at::2, rows, half] = torch.where(flag[at::2][:, rows], y, 0.0)
                    hid[:, rows], cell[:, rows] = hn, cn
            b1, b2 = (h1, c1), (h2, c2)
        else:
            memories = [b1, b2]
            outputs = []
            zeros = x.new_zeros((1, x.shape[1], n))
            for t in range(x.shape[0]):
                halves = []
                for lstm, cols, flag, i in (
                    (self.guide_lstm, GUIDE_FEATURES, is_guide[t : t + 1], 0),
                    (self.scout_lstm, SCOUT_FEATURES, is_scout[t : t + 1], 1),
                ):
                    if not bool(flag.any()):  # this role does not act at step t (every row of a face's step)
                        halves.append(zeros)
                        continue
                    y, (hn, cn) = lstm(x[t : t + 1, :, cols], memories[i])
                    if bool(flag.all()):
                        memories[i] = (hn, cn)
                        halves.append(y)
                        continue
                    memories[i] = (
                        torch.where(flag, hn, memories[i][0]),
                        torch.where(flag, cn, memories[i][1]),
                    )
                    halves.append(torch.where(flag, y, 0.0))
                outputs.append(torch.cat(halves, dim=2))
            out = torch.cat(outputs)
            b1, b2 = memories
        return out, (torch.cat((b1[0], b2[0]), dim=2), torch.cat((b1[1], b2[1]), dim=2))


class TurnLstmPolicy(RecurrentActorCriticPolicy):
    """sb3-contrib's recurrent actor-critic with the role-gated actor memory (module docstring).

    :param observation_space: the turn-taking face's ``Box``. :param action_space: ``Box(-1, 1, (2,))``.
    :param lr_schedule: learning-rate schedule.
    :param role_lstm_size: H, the size of each role's memory (the critic's LSTM has 2H).
    :param k: the scout's maximum step the features use (the training script sets the game's).
    :param kwargs: :class:`RecurrentActorCriticPolicy` arguments (``net_arch``, ``log_std_init``,
        ``ortho_init``, ``activation_fn``, ``lstm_kwargs``, …), except those of :data:`FIXED_KWARGS`.
    :raises ValueError: a fixed argument, or ``role_lstm_size`` < 1.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        role_lstm_size: int = 64,
        k: float | None = None,
        **kwargs: Any,
    ) -> None:
        fixed = sorted(set(kwargs) & set(FIXED_KWARGS))
        if fixed:
            raise ValueError(f"policy_kwargs {', '.join(fixed)} are fixed by the turn-taking policy")
        if isinstance(role_lstm_size, bool) or not isinstance(role_lstm_size, int) or role_lstm_size < 1:
            raise ValueError(f"role_lstm_size must be an integer >= 1, got {role_lstm_size!r}")
        if not isinstance(observation_space, spaces.Box) or observation_space.shape != (OBS_DIM,):
            raise ValueError(
                f"TurnLstmPolicy needs the turn-taking face's observations, got {observation_space}"
            )
        self.role_lstm_size = role_lstm_size
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            lstm_hidden_size=2 * role_lstm_size,
            n_lstm_layers=1,
            shared_lstm=False,
            enable_critic_lstm=True,
            features_extractor_class=TurnFeatures,
            features_extractor_kwargs={"k": k},
            **kwargs,
        )
        self.lstm_actor = RoleGatedLSTM(self.features_dim, role_lstm_size)  # type: ignore[assignment]
        self.lstm_actor.to(self.device)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    @staticmethod
    def _process_sequence(
        features: torch.Tensor,
        lstm_states: tuple[torch.Tensor, torch.Tensor],
        episode_starts: torch.Tensor,
        lstm: nn.LSTM,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """sb3-contrib's ``_process_sequence``, with sequences that start an episode only at their first
        step (sb3-contrib cuts its training sequences at episode starts) run in one call: zeroing the
        initial state is the reset. Other sequences take sb3-contrib's step by step loop.

        :param features: ``(n_seq · T, F)``. :param lstm_states: ``(h, c)``, each ``(1, n_seq, 2H)``.
        :param episode_starts: ``(n_seq · T,)``. :param lstm: the actor's or the critic's LSTM.
        """
        n_seq = lstm_states[0].shape[1]
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)
        if torch.all(starts[1:] == 0.0):
            keep = (1.0 - starts[0]).view(1, n_seq, 1)
            lstm_states = (keep * lstm_states[0], keep * lstm_states[1])
            episode_starts = torch.zeros_like(episode_starts)
        return RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)

    @property
    def world(self) -> tuple[float, float]:
        """(H, W) the policy was built for (from the observation space)."""
        high = self.observation_space.high  # type: ignore[attr-defined]
        return float(high[GUIDE_COLUMNS][0]), float(high[GUIDE_COLUMNS][1])

    @property
    def k(self) -> float:
        """The scout's maximum step the features use."""
        return cast(TurnFeatures, self.features_extractor).k
