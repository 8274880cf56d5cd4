"""Command-line flags of the game's configuration, shared by ``effcomm``'s commands and the training
front-end (:mod:`agents.frontend`), which both import it from here: neither imports the other for them.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Sequence

from effcomm.envs.config import GuideScoutConfig

#: Help of the ``--no-NAME`` flag of an on-by-default switch: what the flag does.
SWITCH_OFF_HELP = {"context": "the scout does not observe ξ (the no-context ablation; default: it does)"}


def add_config_arguments(p: argparse.ArgumentParser, defaults: bool = True, skip: Sequence[str] = ()) -> None:
    """One flag per field of :class:`GuideScoutConfig` (``--snr-db``, ``--steps-max``, ``--height``, …,
    ``--no-context``), with the field's type, default, choices and help: the config is the one place they
    are written. A field's choices are its ``Literal``'s, or its metadata's ``choices`` (a callable is
    called when the parser is built: ``--channel`` offers the channels registered by then).

    :param p: the (sub)parser. :param defaults: show the dataclass defaults; False leaves every flag
        ``None`` when absent (``effcomm train`` then takes the env id's values). :param skip: fields that
        get no flag here (a sweep takes lists of them)."""
    hints = typing.get_type_hints(GuideScoutConfig)
    for f in dataclasses.fields(GuideScoutConfig):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        text = f.metadata.get("help", f.name)
        if hints[f.name] is bool:  # a switch: --no-NAME turns on-by-default fields off, --NAME the others
            if f.default:  # the flag says what turning the field off does, not what the field means
                text = SWITCH_OFF_HELP.get(f.name, f"turn {f.name} off ({text}; on by default)")
            p.add_argument(
                ("--no-" if f.default else "--") + f.name.replace("_", "-"),
                dest=f.name,
                action="store_const",
                const=not f.default,
                default=f.default if defaults else None,
                help=text + ("" if defaults else " (default: the env id's)"),
            )
            continue
        extra = dict(f.metadata.get("argparse", {}))  # e.g. nargs/metavar/type of a non-scalar field
        listed = f.metadata.get("choices")  # a callable is asked now (the channels: the registry's names)
        choices = listed() if callable(listed) else listed
        if choices is None and not extra:
            choices = typing.get_args(hints[f.name]) or None
        kind = extra.pop("type", str if choices else hints[f.name])
        default = f.default if defaults else None
        shown = f" (default {f.default})" if defaults else " (default: the env id's)"
        p.add_argument(flag, type=kind, choices=choices, default=default, help=text + shown, **extra)
