"""The batched, decentralized policy interface every evaluated scheme implements, and its registry.

A :class:`BatchedPolicy` plays many episodes at once through :class:`~effcomm.envs.GuideScoutGame`.
Each step the evaluator calls ``guide(o₁)`` → the game applies the channel → ``scout(o₂)`` → the game
moves the scout; when episodes end, ``keep(mask)`` drops their rows from the policy's memory
(``b₁``, ``b₂`` in the paper's notation). The guide part may read only o₁ = (p, g) and the scout part
only o₂ = (m̂, p, ξ); a scheme that assumes extra shared knowledge (the heuristics assume the scout knows
the guide's gain d, as the paper does) must say so in its docstring.

A policy may also define ``mark_finished(mask)``: between drops the evaluator passes the mask of rows
whose episodes have ended (their messages and actions are ignored until ``keep`` drops them), so that a
policy can skip their work. And ``warm_up(config)``: the evaluator calls it once before it starts worker
processes (which fork from it), for one-time work such as loading compiled kernels.

Policies are named by a spec string: a registered name (``hc-mmse``, ``hc-2phase``, …) or the path of
a trained checkpoint (``*.zip``), loaded by the agent package that wrote it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation


@runtime_checkable
class BatchedPolicy(Protocol):
    """A guide and a scout acting on a batch of running episodes."""

    name: str

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Start ``n`` new episodes of ``config``.

        :param n: number of episodes.
        :param config: the game's parameters (world size, k, SNR, steps_max).
        """

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """Complex messages ``(n_running,)`` from o₁ = (p, g)."""
        ...

    def scout(self, obs: ScoutObservation) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Actions ``(n_running, 2)``, or per-axis ``(a_x, a_y)``, from o₂ = (m̂, p, ξ)."""
        ...

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the rows where ``mask`` is True (episodes that ended are dropped)."""


PolicyFactory = Callable[..., BatchedPolicy]
_REGISTRY: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``name`` usable as ``--policy name``.

    :param name: the spec string.
    :param factory: callable returning a fresh policy; keyword options of a spec
        ``name:key=value,key=value`` are passed to it (values ``true``/``false`` become bools).
    """
    _REGISTRY[name] = factory


def policy_names() -> list[str]:
    """Registered policy names."""
    _ensure_builtin()
    return sorted(_REGISTRY)


def _ensure_builtin() -> None:
    if not _REGISTRY:
        import effcomm.heuristics  # noqa: F401  (registers the heuristics)


def parse_spec(spec: str) -> tuple[str, dict[str, str | bool]]:
    """Split ``name:key=value,key=value`` into the name and its options.

    :param spec: policy spec string.
    """
    name, _, rest = spec.partition(":")
    options: dict[str, str | bool] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"bad policy option {item!r} in {spec!r}; expected key=value")
        low = value.lower()
        options[key.strip().replace("-", "_")] = {"true": True, "false": False}.get(low, value)
    return name, options


def make_policy(spec: str) -> BatchedPolicy:
    """Build the policy a spec names: a registered name (with options, ``hc-2phase:power=clip``) or a
    checkpoint path (``.zip``).

    :param spec: policy spec or checkpoint path.
    :raises ValueError: unknown name or option, or a checkpoint that is missing or unreadable.
    """
    _ensure_builtin()
    if spec.endswith(".zip") or Path(spec).suffix == ".zip":
        from agents.loading import load_batched_policy

        return load_batched_policy(spec)
    name, options = parse_spec(spec)
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown policy {spec!r}; choose one of {', '.join(policy_names())} or a .zip checkpoint"
        )
    try:
        return _REGISTRY[name](**options)
    except TypeError as exc:
        raise ValueError(f"bad options for policy {name!r}: {exc}") from None
