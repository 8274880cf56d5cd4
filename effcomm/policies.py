"""The batched, decentralized policy interface every evaluated scheme implements, and its registry.

A :class:`BatchedPolicy` plays many episodes at once through :class:`~effcomm.envs.GuideScoutGame`.
Each step the evaluator calls ``guide(o₁)`` → the game applies the channel → ``scout(o₂)`` → the game
moves the scout; when episodes end, ``keep(mask)`` drops their rows from the policy's memory
(``b₁``, ``b₂`` in the paper's notation). The guide part may read only o₁ = (p, g) and the scout part
only o₂ = (m̂, p, ξ); a scheme that assumes extra shared knowledge (the shared-knowledge heuristics
assume the scout knows the guide's gain d, as the paper does) must say so in its docstring and in the
optional attribute ``shared_knowledge: str``: what its halves share beyond the channel, in a few words
(HC (2 Phase): ``"the scout knows the gain used; the guide reads the scout's belief"``), or ``""``
(the default when the attribute is absent: a learned policy, a ``info=decentralized`` heuristic) for a
scheme whose guide and scout use only their own observations. The figures mark such schemes
(:func:`shared_knowledge`, :mod:`effcomm.curves`).

A policy may also define ``mark_finished(mask)``: between drops the evaluator passes the mask of rows
whose episodes have ended (their messages and actions are ignored until ``keep`` drops them), so that a
policy can skip their work. And ``warm_up(config)``: the evaluator calls it once before it starts worker
processes (which fork from it), for one-time work such as loading compiled kernels.

Policies are named by a spec string: a registered name (``hc-mmse``, ``hc-2phase``, ``hc-search``, with
options ``name:key=value,…``) or a checkpoint that a registered *loader* reads. The core knows no agent:
an agent package registers a loader (:func:`register_loader`) when it is imported, and declares it as a
Python entry point of the group :data:`LOADER_GROUP` (``[project.entry-points."effcomm.loaders"]`` in its
``pyproject.toml``, naming a function of no arguments that registers it), which :func:`make_policy` reads
the first time a spec is neither a policy name nor readable by the loaders registered so far. So
``effcomm eval --policy model.zip`` works without importing the agents, and a second learner plugs in
with a loader of its own.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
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


def shared_knowledge(policy: object) -> str:
    """A policy's ``shared_knowledge`` (see the module docstring): ``""`` when it has none."""
    return str(getattr(policy, "shared_knowledge", "") or "")


PolicyFactory = Callable[..., BatchedPolicy]
_REGISTRY: dict[str, PolicyFactory] = {}

#: The modules that register the built-in policies (imported once, on first use of the registry).
BUILTIN_MODULES = ("effcomm.heuristics", "effcomm.heuristics.binary")
_builtins_loaded = False

#: Entry-point group of checkpoint loaders.
LOADER_GROUP = "effcomm.loaders"


@dataclass(frozen=True)
class Loader:
    """A reader of trained checkpoints (see :func:`register_loader`)."""

    name: str
    can_load: Callable[[str], bool]
    load: Callable[[str], BatchedPolicy]
    description: str = ""


_LOADERS: dict[str, Loader] = {}
#: Entry points that failed to load: name → one-line reason (reported when a spec finds no loader).
_BROKEN_LOADERS: dict[str, str] = {}
_entry_points_read = False

#: How to install the learners (torch, SB3: the ``rl`` extra), named by errors that need them.
RL_EXTRA_HINT = "pip install -e '.[rl]' -c constraints.txt"


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``name`` usable as ``--policy name``.

    :param name: the spec string.
    :param factory: callable returning a fresh policy; keyword options of a spec
        ``name:key=value,key=value`` are passed to it (values ``true``/``false`` become bools).
    """
    _REGISTRY[name] = factory


def register_loader(
    name: str, can_load: Callable[[str], bool], load: Callable[[str], BatchedPolicy], description: str = ""
) -> None:
    """Make checkpoints that ``can_load`` accepts usable as ``--policy PATH`` (registering a name again
    replaces its loader).

    :param name: the loader's name (e.g. ``"rmaddpg"``), listed in error messages.
    :param can_load: whether a spec is this loader's; should be cheap and not read the file (e.g. by
        suffix), so that a missing or broken checkpoint gets the loader's own error from ``load``.
    :param load: builds the policy from the spec; raises ``ValueError`` (one line) for a checkpoint it
        cannot read.
    :param description: what the loader reads, for error messages (e.g. ``"R-MADDPG *.zip"``).
    """
    _LOADERS[name] = Loader(name, can_load, load, description)


def policy_names() -> list[str]:
    """Registered policy names (the built-in heuristics and any registered since)."""
    _ensure_builtin()
    return sorted(_REGISTRY)


def loader_names() -> list[str]:
    """Names of the checkpoint loaders, those declared as entry points included."""
    _read_entry_points()
    return sorted(_LOADERS)


def _ensure_builtin() -> None:
    """Import the built-in policies' modules once (they call :func:`register_policy`), whatever else
    has been registered before."""
    global _builtins_loaded
    if not _builtins_loaded:
        _builtins_loaded = True
        for module in BUILTIN_MODULES:
            importlib.import_module(module)


def _read_entry_points() -> None:
    """Call, once, every registration function declared in the entry-point group :data:`LOADER_GROUP`."""
    global _entry_points_read
    if _entry_points_read:
        return
    _entry_points_read = True
    for ep in entry_points(group=LOADER_GROUP):
        try:
            ep.load()()
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break the other policies
            why = f"{ep.value}: {type(exc).__name__}: {exc}".splitlines()[0]
            _BROKEN_LOADERS[ep.name] = why + (f", {RL_EXTRA_HINT}" if isinstance(exc, ImportError) else "")


def _find_loader(spec: str) -> Loader | None:
    for loader in _LOADERS.values():
        if loader.can_load(spec):
            return loader
    return None


def _loaders_text() -> str:
    """The loaders (and broken entry points) for an error message, on one line."""
    readers = [f"{lo.name} ({lo.description})" if lo.description else lo.name for lo in _LOADERS.values()]
    text = f", or a checkpoint of a loader: {', '.join(readers)}" if readers else "; no checkpoint loader"
    if _BROKEN_LOADERS:
        broken = "; ".join(f"{k} ({v})" for k, v in _BROKEN_LOADERS.items())
        text += f"; loaders that failed to load: {broken}"
    return text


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
    checkpoint a registered loader reads (e.g. ``model.zip``, R-MADDPG; :func:`register_loader`).

    :param spec: policy spec or checkpoint path.
    :raises ValueError: unknown name or option, or a checkpoint that no loader reads or that is missing
        or unreadable (one line).
    """
    _ensure_builtin()
    name, _, _ = spec.partition(":")
    if name not in _REGISTRY:
        loader = _find_loader(spec)
        if loader is None:
            _read_entry_points()
            loader = _find_loader(spec)
        if loader is not None:
            return loader.load(spec)
        names = ", ".join(policy_names())
        raise ValueError(f"unknown policy {spec!r}; choose one of {names}{_loaders_text()}")
    name, options = parse_spec(spec)
    try:
        return _REGISTRY[name](**options)
    except TypeError as exc:
        raise ValueError(f"bad options for policy {name!r}: {exc}") from None
