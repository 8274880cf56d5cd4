"""effcomm: effective (goal-oriented) communication in multi-agent RL.

Importing the package registers the Gymnasium ids of :data:`effcomm.envs.ENV_IDS`
(``effcomm/GuideScout-v0``, ``effcomm/GuideScoutNoContext-v0``, ``effcomm/GuideScoutSmall-v0``,
``effcomm/GuideScoutSNR-v0``), so ``import effcomm`` followed by
``gymnasium.make("effcomm/GuideScout-v0")`` works. The import stays cheap: it loads numpy and gymnasium
only (no torch, no numba, no matplotlib; ``tests/test_conventions.py`` checks ``sys.modules``).
"""

from effcomm.envs import register_envs as _register_envs

_register_envs()  # idempotent (effcomm.envs registers on import too)
