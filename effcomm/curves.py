"""The paper's figures: failure probability vs SNR (Fig. 1) and vs steps_max (Fig. 2), as CSV and PNG.

Each point is a :func:`~effcomm.evaluation.failure_probability` run on the same seed (so the schemes
see the same episodes), over a fixed count or under a :class:`~effcomm.stopping.StoppingRule` (a failure
target between a minimum and a cap; the cap may differ per scheme, :func:`per_scheme_rules`). The plots
are log-scale with their 95 % intervals (Wilson for a fixed count); a point with no failure is
drawn at its upper confidence bound as a ``v`` marker. Channel-only converses from
:mod:`effcomm.limits` are drawn as reference lines, labelled with what they bound; a designed scheme whose
halves share knowledge beyond the channel (the paper's HC assumptions, ``info=shared``) is marked so in
the legend (:func:`legend_label`) and in the CSV's ``info`` column, since those lines do not bound it.

Learned agents come from a zoo index (:func:`read_zoo_index`, ``runs/zoo/index.csv``): one row per
(checkpoint, point) with the learner (``algo``), the point (``snr_db``, ``steps_max``), whether the scout
sees the context bit, the training ``seed``, the ``kind`` of snapshot and the training ``recipe``. A row
is evaluated only at the point it names, when that point is on a figure, on the same episodes as the
heuristics. The core never imports an agent: a row's path is a spec that
:func:`effcomm.policies.make_policy` resolves through its checkpoint loaders. A learned scheme is named
``<algo>`` (``<algo>-nocontext`` when its scout does not see ξ); with several training seeds at a point it
is drawn as the median over the seeds with their min–max band.

On another channel than AWGN (the base config's ``channel``, docs/channels.md) the figures are named by
the channel (:func:`channel_tag`: ``fig1_rayleigh-fast-csi.png``, ``fig1_bsc-8.csv``, …), so that the
AWGN figures ``fig1.*`` / ``fig2.*`` are never overwritten, and their CSVs add the channel's columns
(:data:`CHANNEL_FIELDS`). On Rayleigh fading Fig. 1 is drawn against the *average* SNR; on the binary
channels, which have no SNR, against the crossover / erasure probability ``pb`` (a linear axis), and
Fig. 2 at one ``pb``. The converses of :mod:`effcomm.limits` are computed for the AWGN channel and are
drawn on AWGN only. A scheme that refuses the channel (its ``reset`` raises a one-line ``ValueError``, e.g.
every HC scheme on a fading channel without receiver CSI or on a binary channel) is skipped and reported
(:func:`channel_refusal`). A zoo index row names its channel (``channel``, :func:`zoo_channel`: ``awgn``
or the figures' tag, ``rayleigh-fast-csi``, ``bsc-8``, …; an index without the column is all AWGN) and,
on a binary channel, its ``pb`` in place of the SNR; a figure draws the rows of its own channel only.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from effcomm.channel import CHANNELS, channel_class, channel_names, make_channel
from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig, config_columns
from effcomm.evaluation import EvalResult, failure_probability, stopping_rule
from effcomm.io import atomic_write, atomic_write_text
from effcomm.stopping import StoppingRule

FIG1_SNRS = tuple(float(x) for x in np.arange(-10.0, 5.0 + 1e-9, 1.0))
FIG2_STEPS = (40, 45, 50, 55)
#: Fig. 1's ``pb`` grid on a binary channel (crossover or erasure probability).
FIG1_PBS = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
#: Fig. 2's ``pb`` on a binary channel (the config's default).
FIG2_PB = 0.1
#: Columns of :func:`results_csv` (the fields of ``effcomm eval``'s JSON; :mod:`effcomm.sweep` builds
#: its own columns on these).
CSV_FIELDS = (
    "policy",
    "snr_db",
    "steps_max",
    "episodes",
    "seed",
    "failures",
    "p_fail",
    "ci95_lo",
    "ci95_hi",
    "mean_steps",
    "mean_power",
    "max_power",
    "seconds",
    "stop",
    "target_failures",
    "rel_precision",
    "min_episodes",
    "max_episodes",
)
#: Columns of ``fig1.csv`` and ``fig2.csv``: ``policy`` is the scheme (a heuristic's spec as given, or
#: ``<algo>[-nocontext]`` for a learned row), ``eval_seed`` the episodes' seed, ``spec`` the spec or
#: checkpoint evaluated, ``seed`` a learned model's training seed and ``recipe`` its training recipe
#: (both empty for a heuristic), ``info`` whether a designed scheme assumes shared knowledge (below).
CURVES_CSV_FIELDS = (
    *("eval_seed" if field == "seed" else field for field in CSV_FIELDS),
    "spec",
    "seed",
    "recipe",
    "context",
    "info",
)
#: The ``info`` column: ``shared`` for a scheme whose halves share knowledge beyond the channel
#: (:func:`~effcomm.policies.shared_knowledge`), ``decentralized`` for a designed scheme that shares
#: none, empty for a learned row; the legend marks the shared ones with :data:`SHARED_MARK`.
SHARED_MARK = " — shared knowledge"
#: Columns a zoo index must have (others are ignored).
ZOO_FIELDS = ("path", "algo", "snr_db", "steps_max", "context", "seed", "kind", "recipe")
#: Columns a zoo index may have (an index without them is read as all AWGN, as indexes were before
#: channels were named): ``channel``, the row's channel as :func:`zoo_channel` names it, and ``pb``, the
#: crossover / erasure probability of a binary channel's row (whose ``snr_db`` is then empty).
ZOO_CHANNEL_FIELDS = ("channel", "pb")
#: The recipe drawn unless others are named.
DEFAULT_ZOO_RECIPES = ("default",)
#: The learners drawn unless others are named (the figures' learned agent is the paper's R-MADDPG; the
#: RecurrentPPO baseline is drawn with ``algos=("rmaddpg", "recurrentppo")``, ``--zoo-algo``).
DEFAULT_ZOO_ALGOS = ("rmaddpg",)
_SNR_TOL = 1e-6


def sends_bits(channel: GuideScoutConfig | str) -> bool:
    """Whether a channel sends bits (:attr:`~effcomm.channel.Channel.sends_bits`): it has no SNR, Fig. 1 is
    drawn against ``pb`` and a zoo row gives ``pb`` in place of ``snr_db``.

    :param channel: a game, or a registered channel's name (an unknown name: False).
    """
    name = channel if isinstance(channel, str) else channel.channel
    return name in CHANNELS and CHANNELS[name].sends_bits


def channel_tag(config: GuideScoutConfig) -> str:
    """The channel's part of a figure's file name (:meth:`~effcomm.channel.Channel.tag`): ``""`` on AWGN
    (``fig1.png``, as always), ``rayleigh-fast-csi`` / ``rayleigh-block-nocsi`` …, ``bsc-8`` / ``bec-8``
    (the bits a step).

    :param config: the figure's game (its channel and the channel's parameters).
    """
    return make_channel(config).tag()


def zoo_channel(config: GuideScoutConfig) -> str:
    """A zoo index's name of a config's channel: :func:`channel_tag`, and ``awgn`` for AWGN.

    :param config: a game (its channel and the channel's parameters; the SNR and ``pb`` are operating
        points, not part of the name)."""
    return channel_tag(config) or "awgn"


def zoo_channel_fields(name: str) -> dict[str, Any]:
    """The channel fields of :class:`~effcomm.envs.config.GuideScoutConfig` (``channel``, ``fading``,
    ``csi``, ``bits``) that :func:`zoo_channel` names ``name``: the inverse of :func:`zoo_channel`
    (the registered channel whose name the tag starts with, and its
    :meth:`~effcomm.channel.Channel.fields_from_tag`), checked by making the name again from them.

    :param name: ``awgn``, ``rayleigh-fast-csi``, ``rayleigh-block-nocsi``, ``bsc-8``, ….
    :raises ValueError: a name :func:`zoo_channel` never makes (one line).
    """
    kinds = [k for k in channel_names() if name == k or name.startswith(k + "-")]
    again, fields = None, {}
    if kinds:
        kind = max(kinds, key=len)  # the longest name that fits ("a-b-4" is channel "a-b"'s, not "a"'s)
        try:
            fields = {"channel": kind, **CHANNELS[kind].fields_from_tag(name[len(kind) + 1 :])}
            again = zoo_channel(GuideScoutConfig(**fields))
        except (ValueError, TypeError):
            again = None
    if again != name:
        patterns = ", ".join(cls.tag_pattern() for cls in CHANNELS.values())
        raise ValueError(
            f"unknown channel {name!r}: expected one of {patterns} (e.g. rayleigh-fast-csi, bsc-8)"
        )
    return fields


def figure_stem(config: GuideScoutConfig, number: int) -> str:
    """A figure's file name without its suffix: ``fig1`` on AWGN, ``fig1_<channel tag>`` otherwise.

    :param config: the figure's game. :param number: 1 or 2.
    """
    tag = channel_tag(config)
    return f"fig{number}_{tag}" if tag else f"fig{number}"


def curves_fields(config: GuideScoutConfig) -> tuple[str, ...]:
    """A figure's CSV columns: :data:`CURVES_CSV_FIELDS`, and on another channel than AWGN the channel's
    columns :data:`~effcomm.envs.config.CHANNEL_FIELDS` (those it does not use at their defaults, as
    :func:`~effcomm.envs.config.config_columns` fills them in). :param config: the figure's game."""
    return CURVES_CSV_FIELDS if config.channel == "awgn" else (*CURVES_CSV_FIELDS, *CHANNEL_FIELDS)


def fig1_axis(config: GuideScoutConfig) -> str:
    """Fig. 1's x field: ``snr_db`` (the average SNR on fading), or ``pb`` on a channel that sends bits."""
    return "pb" if sends_bits(config) else "snr_db"


def _fig1_label(config: GuideScoutConfig) -> str:
    """Fig. 1's x label (:attr:`~effcomm.channel.Channel.axis_label`). :param config: the figure's game."""
    return channel_class(config.channel).axis_label


def channel_words(config: GuideScoutConfig) -> str:
    """The channel as titles and messages name it (:meth:`~effcomm.channel.Channel.title`):
    ``rayleigh (fast, CSI)``, ``bsc (8 bits)`` (a figure's ``pb`` is its axis, or Fig. 2's, so it is left
    out). :param config: the figure's game."""
    return make_channel(config).title()


def channel_refusal(spec: str, config: GuideScoutConfig) -> str | None:
    """Why a scheme does not run on a config's channel (its one-line ``ValueError`` from ``reset``), or
    None where it runs. A refusal is the channel's (every HC scheme without receiver CSI or on a binary
    channel, ``hc-search:info=shared`` off AWGN), so one config of the channel is asked.

    :param spec: a policy spec. :param config: a point of the figure.
    """
    from effcomm.policies import make_policy

    policy = make_policy(spec)
    try:
        policy.reset(1, config)
    except ValueError as exc:
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return None


@dataclass(frozen=True)
class ZooRow:
    """One row of a zoo index: a trained checkpoint and the point it was trained for.

    :param path: the checkpoint, resolved (see :func:`read_zoo_index`); a spec for
        :func:`~effcomm.policies.make_policy`.
    :param algo: the learner (``rmaddpg``, …).
    :param snr_db: the point's SNR (dB; the average SNR on fading); None on a binary channel (no SNR).
    :param steps_max: the point's episode length.
    :param context: whether the scout observes ξ.
    :param seed: the training seed.
    :param kind: ``final`` or ``selected`` snapshot.
    :param recipe: the training recipe (``default``, ``paper``, …).
    :param listed: the checkpoint's path as the index writes it (relative to the project root).
    :param channel: the channel the model was trained on, as :func:`zoo_channel` names it.
    :param pb: the point's crossover / erasure probability on a binary channel (None elsewhere).
    """

    path: str
    algo: str
    snr_db: float | None
    steps_max: int
    context: bool
    seed: int
    kind: str
    recipe: str
    listed: str = ""
    channel: str = "awgn"
    pb: float | None = None

    @property
    def scheme(self) -> str:
        """The scheme's name on the figures: ``<algo>``, with ``-nocontext`` when the scout lacks ξ."""
        return self.algo if self.context else f"{self.algo}-nocontext"

    def config(self, base: GuideScoutConfig | None = None) -> GuideScoutConfig:
        """The game of the row's point: ``base`` (default the paper's world) on the row's channel, at its
        SNR (or ``pb`` on a binary channel), steps_max and context setting.

        :param base: the world's other parameters (its channel fields are replaced by the row's).
        """
        base = base or GuideScoutConfig()
        fields = zoo_channel_fields(self.channel)
        defaults = GuideScoutConfig()
        point: dict[str, Any] = {"fading": defaults.fading, "csi": defaults.csi, "bits": defaults.bits}
        point |= {"pb": defaults.pb if self.pb is None else self.pb, **fields}
        if self.snr_db is not None:
            point["snr_db"] = self.snr_db
        return base.replace(**point, steps_max=self.steps_max, context=self.context)


@dataclass
class CurvePoint:
    """One row of a figure's CSV: a scheme evaluated at one point.

    :param scheme: the ``policy`` column (heuristic spec as given, or :attr:`ZooRow.scheme`).
    :param spec: the spec or checkpoint evaluated.
    :param result: the evaluation (its ``seed`` is the episodes' seed).
    :param train_seed: a learned model's training seed (None for a heuristic).
    :param recipe: a learned model's recipe ('' for a heuristic).
    :param shared_knowledge: what the scheme's halves share beyond the channel ('' for none,
        :func:`~effcomm.policies.shared_knowledge`).
    """

    scheme: str
    spec: str
    result: EvalResult
    train_seed: int | None = None
    recipe: str = ""
    shared_knowledge: str = ""

    @property
    def info(self) -> str:
        """The ``info`` column: ``shared``, ``decentralized``, or empty for a learned row."""
        if self.learned:
            return ""
        return "shared" if self.shared_knowledge else "decentralized"

    @property
    def learned(self) -> bool:
        """Whether the row is a learned model's (it has a training seed)."""
        return self.train_seed is not None

    def to_dict(self) -> dict[str, Any]:
        """The row's values by :data:`CURVES_CSV_FIELDS` (and the game's other parameters)."""
        r = self.result
        d = {**config_columns(r.config), **r.to_dict()}
        d["ci95_lo"], d["ci95_hi"] = r.ci95
        del d["ci95"], d["config"]
        d["eval_seed"] = d.pop("seed")
        d.update(
            policy=self.scheme,
            spec=self.spec,
            seed="" if self.train_seed is None else self.train_seed,
            recipe=self.recipe,
            info=self.info,
        )
        return d


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("true", "1", "yes"):
        return True
    if low in ("false", "0", "no"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def _resolve(path: str, index: Path) -> str | None:
    """A row's checkpoint: as written if it exists from the current directory (or is absolute), else
    under the index's folder or the first of its parents where it exists; None if nowhere."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return path if p.exists() else None
    for folder in index.resolve().parents:
        if (folder / p).exists():
            return str(folder / p)
    return None


def read_zoo_index(
    index: str | Path,
    recipes: Sequence[str] | None = DEFAULT_ZOO_RECIPES,
    algos: Sequence[str] | None = DEFAULT_ZOO_ALGOS,
    channels: Sequence[str] | None = None,
) -> list[ZooRow]:
    """The rows of a zoo index (CSV with the columns :data:`ZOO_FIELDS`, and optionally
    :data:`ZOO_CHANNEL_FIELDS`) whose recipe, learner and channel are chosen.

    A relative path is taken from the current directory if it exists there, else from the index's folder
    or the first of its parents where it exists (``runs/zoo/index.csv`` names paths from the project
    root), so the index works from any directory. An index without a ``channel`` column is all AWGN (with
    the column, every row names its channel); a row of a binary channel (``bsc-8``, …) gives ``pb`` and
    leaves ``snr_db`` empty, every other row gives ``snr_db`` and leaves ``pb`` empty.

    :param index: the CSV file.
    :param recipes: the recipes kept (None: all).
    :param algos: the learners (``algo``) kept (None: all).
    :param channels: the channels kept, as :func:`zoo_channel` names them (None: all).
    :raises FileNotFoundError: no such index (one line).
    :raises ValueError: missing columns, a bad value, a kept row whose checkpoint does not exist, or a
        recipe, learner or channel that no row has (one line, naming the file and line).
    """
    index = Path(index)
    if not index.is_file():
        raise FileNotFoundError(f"zoo index {str(index)!r} not found")
    with open(index, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        missing = [f for f in ZOO_FIELDS if f not in header]
        if missing:
            raise ValueError(
                f"zoo index {str(index)!r}: columns {','.join(header) or '(none)'} lack "
                f"{', '.join(missing)} (expected {','.join(ZOO_FIELDS)})"
            )
        raw = [(reader.line_num, dict(row)) for row in reader]
    named = "channel" in header
    rows: list[ZooRow] = []
    seen: dict[str, set[str]] = {"recipe": set(), "algo": set(), "channel": set()}
    for line, row in raw:
        where = f"zoo index {str(index)!r} line {line}"
        values = {f: (row.get(f) or "").strip() for f in (*ZOO_FIELDS, *ZOO_CHANNEL_FIELDS)}
        if not named:
            values["channel"] = "awgn"
        try:
            channel = zoo_channel_fields(values["channel"])["channel"] if values["channel"] else ""
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        binary = sends_bits(channel)
        required = [f for f in (*ZOO_FIELDS, "channel") if not (binary and f == "snr_db")]
        empty = [f for f in required if not values[f]] + (["pb"] if binary and not values["pb"] else [])
        if empty:
            raise ValueError(f"{where}: empty {', '.join(empty)}")
        for kind in seen:
            seen[kind].add(values[kind])
        if any(
            wanted is not None and values[kind] not in wanted
            for kind, wanted in (("recipe", recipes), ("algo", algos), ("channel", channels))
        ):
            continue
        try:
            snr_db, pb = _row_point(values, channel)
            steps_max, seed = int(values["steps_max"]), int(values["seed"])
            if steps_max < 1 or seed < 0:
                raise ValueError(f"need steps_max >= 1 and seed >= 0, got {steps_max}, {seed}")
            context = _parse_bool(values["context"])
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        path = _resolve(values["path"], index)
        if path is None:
            raise ValueError(
                f"{where}: checkpoint {values['path']!r} not found (from the current directory or "
                "the index's folders)"
            )
        rows.append(
            ZooRow(
                path=path,
                algo=values["algo"],
                snr_db=snr_db,
                steps_max=steps_max,
                context=context,
                seed=seed,
                kind=values["kind"],
                recipe=values["recipe"],
                listed=values["path"],
                channel=values["channel"],
                pb=pb,
            )
        )
    for what, wanted in (("recipe", recipes), ("algo", algos), ("channel", channels)):
        absent = [r for r in (wanted or ()) if r not in seen[what]]
        if absent:
            there = ", ".join(sorted(seen[what])) or "none"
            raise ValueError(
                f"zoo index {str(index)!r} has no row of {what} {', '.join(absent)} (it has: {there})"
            )
    return rows


def _row_point(values: Mapping[str, str], channel: str) -> tuple[float | None, float | None]:
    """A zoo row's ``(snr_db, pb)``: the SNR (finite), or on a binary channel ``pb`` (within [0, 1]) and
    no SNR; the other one must be empty. :raises ValueError: one line."""
    from effcomm.channel import validate_probability

    if sends_bits(channel):
        if values["snr_db"]:
            raise ValueError(f"snr_db must be empty on the {channel} channel (no SNR; pb is the point)")
        return None, validate_probability(values["pb"])
    if values["pb"]:
        raise ValueError(f"pb must be empty on the {channel} channel (pb is a binary channel's point)")
    snr_db = float(values["snr_db"])
    if not math.isfinite(snr_db):
        raise ValueError(f"snr_db must be finite, got {values['snr_db']!r}")
    return snr_db, None


def per_scheme_rules(
    rule: StoppingRule, names: Sequence[str | Sequence[str]], caps: Mapping[str, int]
) -> list[StoppingRule]:
    """Each evaluation's rule: ``rule``, with the cap ``caps[name]`` (a fixed rule: that count) where one
    of its names (a spec, a scheme) is in ``caps``.

    :param rule: the run's rule. :param names: each evaluation's name, or its names (first match wins).
    :param caps: name -> cap (``--max-episodes-for NAME=N``).
    :raises ValueError: a name of ``caps`` that no evaluation has (one line).
    """
    groups = [(n,) if isinstance(n, str) else tuple(n) for n in names]
    unknown = [c for c in caps if not any(c in g for g in groups)]
    if unknown:
        there = ", ".join(dict.fromkeys(n for g in groups for n in g))
        raise ValueError(f"a cap names {', '.join(unknown)}, which no evaluation is (they are: {there})")
    rules = []
    for group in groups:
        hit = next((caps[n] for n in group if n in caps), None)
        rules.append(rule if hit is None else rule.with_cap(hit))
    return rules


def sweep(
    policies: Sequence[str],
    configs: Sequence[GuideScoutConfig],
    episodes: int | None,
    seed: int,
    workers: int = 1,
    progress: bool = False,
    on_result: Callable[[EvalResult], None] | None = None,
    stopping: StoppingRule | None = None,
) -> list[EvalResult]:
    """Evaluate every policy at every config.

    :param policies: policy specs.
    :param configs: game parameters of each point.
    :param episodes: episodes per point (None with ``stopping``).
    :param seed: seed shared by all points.
    :param workers: worker processes per point.
    :param progress: progress bars.
    :param on_result: called after each point (e.g. to log).
    :param stopping: a stopping rule instead of ``episodes``.
    """
    results = []
    for spec in policies:
        for cfg in configs:
            r = failure_probability(
                spec, cfg, episodes, seed, stopping=stopping, workers=workers, progress=progress
            )
            assert isinstance(r, EvalResult)
            results.append(r)
            if on_result is not None:
                on_result(r)
    return results


def results_csv(results: Sequence[EvalResult], fields: Sequence[str] = CSV_FIELDS) -> str:
    """CSV text of a list of results, one row each.

    :param results: the rows.
    :param fields: the columns (:data:`CSV_FIELDS` by default; fields of the game config, such as ``k``
        or ``context``, may be named too).
    """
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(fields)
    for r in results:
        d = {**config_columns(r.config), **r.to_dict()}
        d["ci95_lo"], d["ci95_hi"] = r.ci95
        writer.writerow([d[f] for f in fields])
    return buf.getvalue()


def points_csv(points: Sequence[CurvePoint], fields: Sequence[str] = CURVES_CSV_FIELDS) -> str:
    """CSV text of a figure's rows (``fig1.csv``, ``fig2.csv``).

    :param points: the rows.
    :param fields: the columns (:data:`CURVES_CSV_FIELDS` by default; the game's parameters may be
        named too).
    """
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(fields)
    for point in points:
        d = point.to_dict()
        writer.writerow([d[f] for f in fields])
    return buf.getvalue()


def _job_bar(total: int) -> Any:
    """The whole job's progress bar, counted in evaluations."""
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="point", desc="curves")


def summary_table(csv_path: str | Path, x_field: str, max_columns: int = 6) -> str:
    """A short text table of a figure's CSV: one row per scheme (a learned recipe's median over its
    training seeds), P_fail at up to ``max_columns`` of the figure's points (every n-th point, 0 dB among
    them when it is drawn).

    A zero is written ``0 (<u)`` with ``u`` the upper end of the 95 % interval (the median's for a learned
    recipe). Missing points are ``-``.

    :param csv_path: ``fig1.csv`` or ``fig2.csv`` (:data:`CURVES_CSV_FIELDS`).
    :param x_field: the figure's axis, ``snr_db`` or ``steps_max``.
    :param max_columns: the most points shown.
    """
    with open(csv_path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    xs = sorted({float(r[x_field]) for r in rows})
    anchor = xs.index(0.0) if 0.0 in xs else 0  # every stride-th point, 0 dB among them when drawn
    stride = 1
    while len(range(anchor % stride, len(xs), stride)) > max_columns:
        stride += 1
    xs = xs[anchor % stride :: stride]
    groups: dict[str, dict[float, list[tuple[float, float]]]] = {}
    several = len({r.get("channel", "") for r in rows}) > 1  # a reference curve on another channel
    for r in rows:
        name = f"{r['policy']} ({r['recipe']})" if r.get("recipe") else r["policy"]
        if several:
            name += f" [{r['channel']}]"
        at = groups.setdefault(name, {}).setdefault(float(r[x_field]), [])
        at.append((float(r["p_fail"]), float(r["ci95_hi"])))

    def cell(values: list[tuple[float, float]] | None) -> str:
        if not values:
            return "-"
        p = float(np.median([v[0] for v in values]))
        return f"{p:.2g}" if p > 0 else f"0 (<{float(np.median([v[1] for v in values])):.1g})"

    if x_field == "pb":
        header = ["scheme", *(f"pb {x:g}" for x in xs)]
    else:
        unit = " dB" if x_field == "snr_db" else " steps"
        header = ["scheme", *(f"{x:g}{unit}" for x in xs)]
    body = [[name, *(cell(at.get(x)) for x in xs)] for name, at in groups.items()]
    widths = [max(len(line[i]) for line in (header, *body)) for i in range(len(header))]

    def fmt(line: list[str]) -> str:
        cells = [line[0].ljust(widths[0]), *(c.rjust(w) for c, w in zip(line[1:], widths[1:], strict=True))]
        return "  ".join(cells)

    return "\n".join(fmt(line) for line in (header, *body))


def _xvalue(result: EvalResult, xkey: str) -> float:
    """A result's value on a figure's axis: its ``snr_db`` or ``steps_max``, or a config field (``pb``)."""
    if hasattr(result, xkey):
        return float(getattr(result, xkey))
    return float(config_columns(result.config)[xkey])


def _channel_of(point: CurvePoint) -> str:
    return str(point.result.config.get("channel", "awgn"))


def _floor(points: Sequence[CurvePoint]) -> float:
    """The lowest value drawn: the lower Wilson bound of a point with failures, else its upper bound."""
    values = [p.result.ci95[0] if p.result.failures else p.result.ci95[1] for p in points]
    return min([1.0, *values])


def _plot_heuristic(ax: Any, rows: Sequence[CurvePoint], xkey: str, label: str) -> None:
    x = np.array([_xvalue(r.result, xkey) for r in rows], dtype=float)
    p = np.array([r.result.p_fail for r in rows])
    lo = np.array([r.result.ci95[0] for r in rows])
    hi = np.array([r.result.ci95[1] for r in rows])
    pos = p > 0
    (line,) = ax.plot(x[pos], p[pos], "o-", label=label if pos.any() else None, ms=4)
    ax.errorbar(
        x[pos],
        p[pos],
        yerr=[p[pos] - lo[pos], hi[pos] - p[pos]],
        fmt="none",
        ecolor=line.get_color(),
        capsize=2,
    )
    if (~pos).any():
        ax.plot(x[~pos], hi[~pos], "v", color=line.get_color(), ms=6, label=None if pos.any() else label)


def _plot_reference(ax: Any, rows: Sequence[CurvePoint], xkey: str, label: str, color: Any) -> None:
    """A reference curve (a scheme on AWGN beside its curve on the figure's channel): dashed, without
    intervals, ``v`` at the upper bound of a point with no failure."""
    x = np.array([_xvalue(r.result, xkey) for r in rows], dtype=float)
    p = np.array([r.result.p_fail for r in rows])
    hi = np.array([r.result.ci95[1] for r in rows])
    pos = p > 0
    (line,) = ax.plot(
        x[pos], p[pos], "x--", color=color, ms=4, lw=1.0, alpha=0.8, label=label if pos.any() else None
    )
    if (~pos).any():
        mark = line.get_color()
        ax.plot(x[~pos], hi[~pos], "v", mfc="none", color=mark, ms=5, label=None if pos.any() else label)


def _plot_learned(ax: Any, rows: Sequence[CurvePoint], xkey: str, label: str, bottom: float) -> None:
    """Median over the training seeds at each point (``v`` at the median upper bound where the median
    is 0), with the min–max band over the seeds where there are several (clipped at the axis)."""
    xs = sorted({float(_xvalue(r.result, xkey)) for r in rows})
    med, band_lo, band_hi, zero, counts = [], [], [], [], []
    for at_x in xs:
        at = [r.result for r in rows if float(_xvalue(r.result, xkey)) == at_x]
        counts.append(len(at))
        p = np.array([r.p_fail for r in at])
        m = float(np.median(p))
        zero.append(m == 0)
        med.append(m if m > 0 else float(np.median([r.ci95[1] for r in at])))
        band_lo.append(max(float(p.min()), bottom))
        band_hi.append(max(float(p.max()), bottom))
    x, y, z = np.array(xs), np.array(med), np.array(zero)
    n_max = max(counts)
    many = n_max > 1
    upto = "" if min(counts) == n_max else "up to "
    text = f"{label} (median of {upto}{n_max} seeds, min–max)" if many else label
    (line,) = ax.plot(x[~z], y[~z], "s-", ms=5, lw=1.6, label=text if (~z).any() else None)
    color = line.get_color()
    if z.any():
        ax.plot(x[z], y[z], "v", color=color, ms=7, label=None if (~z).any() else text)
    if many:
        ax.fill_between(x, band_lo, band_hi, color=color, alpha=0.2, lw=0)
        if len(x) == 1:  # a band of one point: a vertical bar
            ax.plot([x[0], x[0]], [band_lo[0], band_hi[0]], color=color, lw=4, alpha=0.3)


def legend_label(point: CurvePoint) -> str:
    """A designed scheme's legend label: its spec, marked with :data:`SHARED_MARK` when its halves share
    knowledge beyond the channel (then the channel-only converses do not bound it)."""
    return point.scheme + (SHARED_MARK if point.info == "shared" else "")


def _plot(
    points: Sequence[CurvePoint],
    xkey: str,
    xlabel: str,
    title: str,
    bounds: dict[str, tuple[np.ndarray, np.ndarray]],
    path: Path,
    channel: str = "awgn",
) -> None:
    """Draw one figure: the ``channel``'s curves (heuristics with their 95 % intervals, learned medians
    with their bands), the reference curves of another channel (dashed, in their scheme's colour) and the
    converses in ``bounds``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 6.0))
    bottom = max(_floor(points) / 3.0, 1e-7)
    main = [p for p in points if _channel_of(p) == channel]
    colors: dict[str, Any] = {}
    for key in dict.fromkeys((p.scheme, p.recipe, p.learned) for p in main):
        scheme, recipe, learned = key
        rows = sorted(
            (p for p in main if (p.scheme, p.recipe, p.learned) == key),
            key=lambda p: _xvalue(p.result, xkey),
        )
        if learned:
            _plot_learned(ax, rows, xkey, f"{scheme}, {recipe} recipe", bottom)
        else:
            first = len(ax.lines)
            _plot_heuristic(ax, rows, xkey, legend_label(rows[0]))
            colors[scheme] = ax.lines[first].get_color()  # its curve's (the first line it drew)
    reference = [p for p in points if _channel_of(p) != channel]  # the AWGN reference curves
    for scheme in dict.fromkeys(p.scheme for p in reference):
        rows = sorted((p for p in reference if p.scheme == scheme), key=lambda p: _xvalue(p.result, xkey))
        _plot_reference(ax, rows, xkey, f"{legend_label(rows[0])}, on AWGN", colors.get(scheme))
    for label, (bx, by) in bounds.items():
        keep = by > 0
        ax.plot(bx[keep], by[keep], "--", lw=1.2, label=label)
    ax.set_yscale("log")
    ax.set_ylim(bottom=bottom, top=1.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("P(fail)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1, frameon=False)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    plt.close(fig)


def _bounds_vs_snr(
    snrs: np.ndarray, steps_max: int, n_messages: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    from effcomm.limits import bound_labels, fano_bound, metaconverse_bound

    labels = bound_labels()
    return {
        labels["fano"]: (snrs, np.asarray(fano_bound(snrs, steps_max, n_messages), dtype=float)),
        labels["metaconverse"]: (
            snrs,
            np.asarray(metaconverse_bound(snrs, steps_max, n_messages), dtype=float),
        ),
    }


def _bounds_vs_steps(
    steps: np.ndarray, snr_db: float, n_messages: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    from effcomm.limits import bound_labels, fano_bound, metaconverse_bound

    labels = bound_labels()
    return {
        labels["fano"]: (steps, np.asarray(fano_bound(snr_db, steps, n_messages), dtype=float)),
        labels["metaconverse"]: (
            steps,
            np.asarray(metaconverse_bound(snr_db, steps, n_messages), dtype=float),
        ),
    }


def fig1_configs(
    base: GuideScoutConfig, snrs: Sequence[float], pbs: Sequence[float], steps_max: int
) -> list[GuideScoutConfig]:
    """Fig. 1's points: ``base`` at each SNR, or at each ``pb`` on a binary channel, and ``steps_max``.

    :param base: the game, its channel included. :param snrs: the SNRs (dB). :param pbs: the ``pb``
        grid (binary channels). :param steps_max: Fig. 1's episode length.
    """
    if sends_bits(base):
        return [base.replace(pb=pb, steps_max=steps_max) for pb in pbs]
    return [base.replace(snr_db=s, steps_max=steps_max) for s in snrs]


#: One evaluation to run: ``(scheme, spec, config, training seed or None, recipe)``.
_Job = tuple[str, str, GuideScoutConfig, int | None, str]


def figure_jobs(
    policies: Sequence[str],
    zoo_rows: Sequence[ZooRow],
    snrs: Sequence[float],
    steps_list: Sequence[int],
    fig1_steps: int,
    fig2_snr: float,
    base: GuideScoutConfig,
    pbs: Sequence[float] = FIG1_PBS,
    fig2_pb: float = FIG2_PB,
    awgn_reference: bool = False,
) -> tuple[list[_Job], list[_Job]]:
    """What each figure evaluates: every heuristic at every point, then each zoo row of the figure's
    channel (:func:`zoo_channel` of ``base``) at the point it names if that point is on the figure
    (Fig. 1: its SNR on the grid, or its ``pb`` on the ``pb`` grid of a binary channel, and ``steps_max
    == fig1_steps``; Fig. 2: ``snr_db == fig2_snr`` or ``pb == fig2_pb``, and its ``steps_max`` in the
    list), in the row's context setting. Rows of other channels are left out.

    :param policies: heuristic (or any) specs, drawn at every point.
    :param zoo_rows: learned rows (:func:`read_zoo_index`).
    :param snrs: Fig. 1's SNR grid (dB).
    :param steps_list: Fig. 2's steps_max values.
    :param fig1_steps: Fig. 1's steps_max.
    :param fig2_snr: Fig. 2's SNR (dB; the average SNR on fading).
    :param base: the game's other parameters, its channel included.
    :param pbs: Fig. 1's ``pb`` grid on a binary channel (there instead of ``snrs``).
    :param fig2_pb: Fig. 2's ``pb`` on a binary channel (there instead of ``fig2_snr``).
    :param awgn_reference: on a fading channel, also each policy on AWGN at Fig. 1's SNRs (after the
        channel's jobs).
    """
    fig1_cfgs = fig1_configs(base, snrs, pbs, fig1_steps)
    if sends_bits(base):
        fig2_cfgs = [base.replace(pb=fig2_pb, steps_max=n) for n in steps_list]
    else:
        fig2_cfgs = [base.replace(snr_db=fig2_snr, steps_max=n) for n in steps_list]
    if awgn_reference and base.channel != "awgn":
        if make_channel(base).fading is None:  # the AWGN curve at the same average SNR: fading only
            raise ValueError(f"an AWGN reference is for a fading channel, not the {base.channel} channel")
        awgn = base.replace(channel="awgn", fading="fast", csi=True)
        fig1_cfgs += [awgn.replace(snr_db=s, steps_max=fig1_steps) for s in snrs]
    fig1: list[_Job] = [(spec, spec, cfg, None, "") for spec in policies for cfg in fig1_cfgs]
    fig2: list[_Job] = [(spec, spec, cfg, None, "") for spec in policies for cfg in fig2_cfgs]
    binary = sends_bits(base)
    axis, grid, fig2_at = ("pb", pbs, fig2_pb) if binary else ("snr_db", snrs, fig2_snr)
    for row in zoo_rows:
        at = row.pb if binary else row.snr_db
        if row.channel != zoo_channel(base) or at is None:
            continue  # a model of another channel is drawn on that channel's figures
        on_grid = [x for x in grid if abs(x - at) <= _SNR_TOL]
        if on_grid and row.steps_max == fig1_steps:
            cfg = base.replace(**{axis: on_grid[0]}, steps_max=fig1_steps, context=row.context)
            fig1.append((row.scheme, row.path, cfg, row.seed, row.recipe))
        if abs(at - fig2_at) <= _SNR_TOL and row.steps_max in steps_list:
            cfg = base.replace(**{axis: fig2_at}, steps_max=row.steps_max, context=row.context)
            fig2.append((row.scheme, row.path, cfg, row.seed, row.recipe))
    return fig1, fig2


#: Sub-folder of a curves output folder holding one JSON file per finished evaluation (:func:`point_key`).
POINTS_DIR = "points"


def _file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def point_key(spec: str, config: GuideScoutConfig, episodes: int | StoppingRule, seed: int) -> dict[str, Any]:
    """What identifies one evaluation of a figure: the spec (with a checkpoint's content digest, so a
    retrained file at the same path is not mistaken for the old one), the game, the episode count (or the
    stopping rule: its target, precision, minimum and cap) and the seed. Two runs with equal keys evaluate
    the same episodes with the same policy.

    :param spec: a policy spec or checkpoint path. :param config: the point's game.
    :param episodes: a fixed count, or the :class:`~effcomm.stopping.StoppingRule`. :param seed: the
        episodes' seed.
    """
    rule = episodes if isinstance(episodes, StoppingRule) else StoppingRule.fixed(episodes)
    path = Path(spec)
    digest = _file_digest(path) if path.is_file() else None
    key = {"spec": spec, "sha256": digest, "config": config.to_dict(), "episodes": rule.max_episodes}
    if rule.sequential:  # a fixed count's key is the one it always was (its saved points stay valid)
        key["stopping"] = rule.to_dict()
    return {**key, "seed": seed}


def _point_file(folder: Path, key: dict[str, Any]) -> Path:
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]
    return folder / f"{name}.json"


def load_point(folder: Path, key: dict[str, Any]) -> EvalResult | None:
    """A finished evaluation saved under ``folder`` with exactly this key, else None (also for an
    unreadable file, which is then evaluated again). :param folder: the points folder. :param key:
    :func:`point_key`."""
    path = _point_file(folder, key)
    try:
        data = json.loads(path.read_text())
        if data.get("key") != json.loads(json.dumps(key)):
            return None
        result = dict(data["result"])
        result["ci95"] = tuple(result["ci95"])
        return EvalResult(**result)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def save_point(folder: Path, key: dict[str, Any], result: EvalResult) -> Path:
    """Save a finished evaluation atomically under ``folder`` (:func:`load_point` reads it back)."""
    return atomic_write_text(
        _point_file(folder, key), json.dumps({"key": key, "result": result.to_dict()}, indent=1) + "\n"
    )


def make_curves(
    out_dir: str | Path,
    policies: Sequence[str] = ("hc-mmse", "hc-2phase"),
    episodes: int | None = None,
    seed: int = 0,
    snrs: Sequence[float] = FIG1_SNRS,
    steps_list: Sequence[int] = FIG2_STEPS,
    fig1_steps: int = 45,
    fig2_snr: float = 0.0,
    base: GuideScoutConfig | None = None,
    workers: int = 1,
    progress: bool = False,
    on_result: Callable[[CurvePoint], None] | None = None,
    zoo: str | Path | None = None,
    zoo_recipes: Sequence[str] = DEFAULT_ZOO_RECIPES,
    zoo_algos: Sequence[str] = DEFAULT_ZOO_ALGOS,
    reuse: bool = True,
    stopping: StoppingRule | None = None,
    caps: Mapping[str, int] | None = None,
    pbs: Sequence[float] = FIG1_PBS,
    fig2_pb: float = FIG2_PB,
    awgn_reference: bool = False,
    on_skip: Callable[[str, str], None] | None = None,
) -> dict[str, Path]:
    """Compute Fig. 1 and Fig. 2 and write ``fig1.csv``, ``fig1.png``, ``fig2.csv``, ``fig2.png`` (on
    another channel than AWGN ``fig1_<tag>.*`` and ``fig2_<tag>.*``, :func:`figure_stem`).

    The zoo index is read and every spec built once before any evaluation (a bad index, spec or
    checkpoint fails at once, and nothing is written); a point shared by both figures (Fig. 1's
    ``fig2_snr`` at ``fig1_steps``) is evaluated once and its row written in both.

    The run is resumable: each finished evaluation is saved at once in ``out_dir/points/`` (one JSON file,
    written atomically), and a later run into the same folder reuses every evaluation whose
    :func:`point_key` (spec, checkpoint content, game, episodes, seed) is unchanged, so an interrupted run
    (or a grid too long for one sitting) goes on where it stopped and adding a zoo row costs only its own
    points. The game's dictionary names the channel (except on AWGN, whose keys are what they were before
    channels were named), so a point of one channel is never reused for another. The rows are the same
    whether an evaluation was reused or not (``seconds`` is the time it took when it was made). A change
    of the evaluator's code is not part of the key: ``reuse=False`` (``effcomm curves --fresh``) evaluates
    everything again.

    On another channel than AWGN (``base.channel``) a policy that refuses the channel
    (:func:`channel_refusal`) is skipped and reported to ``on_skip``; no converse is drawn (those of
    :mod:`effcomm.limits` are for the AWGN channel).

    :param out_dir: output folder.
    :param policies: policy specs drawn at every point (the heuristics).
    :param episodes: episodes per point (a fixed count; default 10⁶ unless ``stopping``).
    :param seed: seed of the episodes, shared by all points and schemes.
    :param snrs: Fig. 1 SNR grid (dB; the average SNR on fading; not used on a binary channel).
    :param steps_list: Fig. 2 steps_max values.
    :param fig1_steps: steps_max of Fig. 1.
    :param fig2_snr: SNR of Fig. 2 (not used on a binary channel).
    :param base: base game parameters (world size, k, the channel and its parameters; ``pb`` is set by
        ``pbs`` and ``fig2_pb``).
    :param workers: worker processes per point.
    :param progress: one progress bar for the whole job (evaluations done, reused ones included, and
        the time left at the pace so far).
    :param on_result: callback per evaluation.
    :param zoo: a zoo index (:func:`read_zoo_index`) whose rows of the figures' channel
        (:func:`zoo_channel` of ``base``) are drawn at the points they name.
    :param zoo_recipes: the index's recipes drawn.
    :param zoo_algos: the index's learners drawn.
    :param reuse: reuse the evaluations saved in ``out_dir/points/`` (False: evaluate every point again).
    :param stopping: a :class:`~effcomm.stopping.StoppingRule` instead of ``episodes`` (e.g. 1000 failures,
        at least 10⁴ and at most 10⁶ episodes a point); part of each point's key.
    :param caps: another cap (a fixed rule: another count) for the schemes or specs it names, e.g.
        ``{"hc-search:info=shared": 10**8}`` (:func:`per_scheme_rules`).
    :param pbs: Fig. 1's ``pb`` grid on a binary channel.
    :param fig2_pb: Fig. 2's ``pb`` on a binary channel.
    :param awgn_reference: on Rayleigh fading, also draw each scheme on AWGN at Fig. 1's SNRs (dashed;
        the same episodes' treasures and noise), its rows in Fig. 1's CSV with ``channel`` awgn.
    :param on_skip: called with ``(spec, reason)`` for each policy that refuses the channel.
    :raises ValueError: (one line) a zoo index without a row of the channel (or a bad index), or no
        policy that runs on the channel and no zoo model of it.
    """
    from effcomm.policies import make_policy, shared_knowledge

    out = Path(out_dir)
    base = base or GuideScoutConfig()
    zoo_rows = (
        read_zoo_index(zoo, zoo_recipes, zoo_algos, channels=(zoo_channel(base),)) if zoo is not None else []
    )
    if base.channel != "awgn":  # builds every spec (a bad one fails at once), then asks it the channel
        probe = fig1_configs(base, snrs, pbs, fig1_steps)[0]
        refused = {spec: why for spec in policies if (why := channel_refusal(spec, probe))}
        if refused and len(refused) == len(policies) and not zoo_rows:  # the zoo's models may be all there is
            reasons = "; ".join(f"{spec} ({why})" for spec, why in refused.items())
            raise ValueError(f"no policy runs on the {channel_words(base)} channel: {reasons}")
        for spec, why in refused.items():
            if on_skip is not None:
                on_skip(spec, why)
        policies = [spec for spec in policies if spec not in refused]
    fig1_jobs, fig2_jobs = figure_jobs(
        policies, zoo_rows, snrs, steps_list, fig1_steps, fig2_snr, base, pbs, fig2_pb, awgn_reference
    )
    rule = stopping_rule(episodes, stopping)
    all_jobs = (*fig1_jobs, *fig2_jobs)
    job_rules = per_scheme_rules(rule, [(job[0], job[1]) for job in all_jobs], caps or {})
    rules = {(job[1], job[2]): r for job, r in zip(all_jobs, job_rules, strict=True)}
    shared = {  # validates every spec (and checkpoint) before any work
        spec: shared_knowledge(make_policy(spec)) for spec in dict.fromkeys(job[1] for job in all_jobs)
    }
    done: dict[tuple[str, GuideScoutConfig], EvalResult] = {}
    points_dir = out / POINTS_DIR

    bar = _job_bar(len({(job[1], job[2]) for job in (*fig1_jobs, *fig2_jobs)})) if progress else None

    def run(jobs: Sequence[_Job]) -> list[CurvePoint]:
        points = []
        for scheme, spec, cfg, train_seed, recipe in jobs:
            result = done.get((spec, cfg))
            fresh = result is None
            if result is None:
                key = point_key(spec, cfg, rules[(spec, cfg)], seed)
                result = load_point(points_dir, key) if reuse else None
                if result is None:
                    if bar is not None:
                        bar.set_postfix_str(f"{scheme} {_where(cfg)} {cfg.steps_max} steps")
                    result = failure_probability(
                        spec, cfg, None, seed, stopping=rules[(spec, cfg)], workers=workers
                    )
                    save_point(points_dir, key, result)
                done[(spec, cfg)] = result
                if bar is not None:
                    bar.update(1)
            point = CurvePoint(scheme, spec, result, train_seed, recipe, shared[spec])
            points.append(point)
            if fresh and on_result is not None:
                on_result(point)
        return points

    n_messages = (base.height + 1) * (base.width + 1)
    label = rule.describe() + (" (caps per scheme)" if caps else "")
    fig1, fig2 = run(fig1_jobs), run(fig2_jobs)
    if bar is not None:
        bar.close()
    fields = curves_fields(base)
    stem1, stem2 = figure_stem(base, 1), figure_stem(base, 2)
    paths = {
        "fig1_csv": atomic_write_text(out / f"{stem1}.csv", points_csv(fig1, fields)),
        "fig2_csv": atomic_write_text(out / f"{stem2}.csv", points_csv(fig2, fields)),
    }
    awgn = base.channel == "awgn"
    on = "" if awgn else f" on {channel_words(base)}"
    bounds1: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    bounds2: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if awgn:
        snr_axis = np.linspace(min(snrs), max(snrs), 61)
        steps_axis = np.arange(min(steps_list), max(steps_list) + 1)
        bounds1 = _bounds_vs_snr(snr_axis, fig1_steps, n_messages)
        bounds2 = _bounds_vs_steps(steps_axis, fig2_snr, n_messages)
    where2 = f"pb = {fig2_pb:g}" if sends_bits(base) else f"SNR = {fig2_snr:g} dB"
    if make_channel(base).fading is not None:
        where2 = f"average SNR = {fig2_snr:g} dB"
    # Off AWGN the rule goes to a second line, with why no converse is drawn.
    rule_text = f", {label}" if awgn else f"\n{label}; no converse drawn (effcomm.limits bounds AWGN)"
    _plot(
        fig1,
        fig1_axis(base),
        _fig1_label(base),
        f"Fig. 1{on}: P(fail), steps_max = {fig1_steps}{rule_text}",
        bounds1,
        out / f"{stem1}.png",
        channel=base.channel,
    )
    _plot(
        fig2,
        "steps_max",
        "steps_max",
        f"Fig. 2{on}: P(fail), {where2}{rule_text}",
        bounds2,
        out / f"{stem2}.png",
        channel=base.channel,
    )
    paths["fig1_png"] = out / f"{stem1}.png"
    paths["fig2_png"] = out / f"{stem2}.png"
    return paths


def _where(config: GuideScoutConfig) -> str:
    """A point's place on Fig. 1's axis, for the progress bar: ``-3 dB`` or ``pb 0.05``."""
    if sends_bits(config):
        return f"pb {config.pb:g}"
    return f"{config.snr_db:g} dB"
