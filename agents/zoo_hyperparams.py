"""R-MADDPG's hyperparameters in RL Zoo form, generated from ``agents/hyperparams/rmaddpg_paper.yml``.

The zoo trains R-MADDPG model-free, as the paper does: the project's default recipe
(``agents/hyperparams/rmaddpg.yml``) warm-starts the actors through the differentiable game before (or
instead of) R-MADDPG's updates, which only ``effcomm train`` runs, so the zoo reads the paper-faithful file
(Table I) unless ``--conf-file`` says otherwise.

The project keeps one hyperparameter file, in the zoo's style but with a ``default`` section that every
env id's section overrides (:func:`agents.train.load_hyperparams`). RL Zoo reads a *complete* section per
env id, so ``python -m agents.zoo`` passes this module as the zoo's ``--conf-file``: its ``hyperparams`` is
``{env id: default ∪ that env id's section}`` for every env id of the file, validated like ``effcomm
train`` validates them. Nothing is written to disk and the YAML stays the only source of truth.

``hyperparams`` is built afresh at each access (a module ``__getattr__``), because the zoo updates the
section it reads in place with the command line's ``-params``.

``python -m agents.zoo_hyperparams [FILE]`` prints the expanded table as YAML (a file the zoo reads as
it is, e.g. to edit a copy and pass it with ``--conf-file``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml

__all__ = ["expand"]  # and `hyperparams`, made by the module __getattr__


def expand(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """``{env id: default ∪ section}`` for every env id of a project hyperparameter file (and ``default``).

    :param path: the YAML file (default ``agents/hyperparams/rmaddpg_paper.yml``).
    :raises ValueError: unreadable file, unknown key (same checks as ``effcomm train``).
    """
    from agents.train import HYPERPARAMS_PAPER, load_hyperparams

    path = Path(path) if path is not None else HYPERPARAMS_PAPER
    try:
        table = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read hyperparameters {path}: {exc}") from None
    if not isinstance(table, dict):
        raise ValueError(f"{path}: expected a mapping of env ids, got {type(table).__name__}")
    # "default" too: the zoo falls back on it for an env id the file does not name.
    return {env_id: load_hyperparams(env_id, path, []) for env_id in table}


def __getattr__(name: str) -> Any:
    if name == "hyperparams":
        return expand()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if __name__ == "__main__":
    try:
        print(yaml.safe_dump(expand(sys.argv[1] if len(sys.argv) > 1 else None), sort_keys=False), end="")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
