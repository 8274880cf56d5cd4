"""RecurrentPPO (sb3-contrib) baseline on a decentralized, turn-taking face of the guide–scout game.

* :mod:`agents.recurrentppo.env` — :class:`~agents.recurrentppo.env.TurnTakingVecEnv`, the face;
* :mod:`agents.recurrentppo.policies` — :class:`~agents.recurrentppo.policies.TurnLstmPolicy`, one LSTM
  memory per role, so the scout never sees g;
* :mod:`agents.recurrentppo.train` — ``effcomm train --algo recurrentppo``;
* :mod:`agents.recurrentppo.loading` — the ``recurrentppo`` checkpoint loader (``effcomm eval --policy``).

See ``docs/recurrentppo.md``.
"""
