"""Held-out comparison of the zoo's models with the heuristics, and the zoo folders' model cards:
``python -m agents.zoo_report [PATHS] [--trust-legacy] [--readmes]``.

For every row of ``runs/zoo/index.csv`` (or the paths given), evaluate the model and two heuristics on the
*same* held-out episodes — stream ``seed + 3_000_000`` of the model's training seed, which no training,
selection or figure uses (the figures' test set is seed 0) — on the row's channel (its ``channel`` column,
:meth:`effcomm.curves.ZooRow.config`):

* the comparison on equal terms (:func:`equal_terms`): the best heuristic whose guide and scout read only
  their own observations, as the learned agents do, among those that run on the channel — on AWGN and on
  Rayleigh fading with CSI HC (Search) with ``info=decentralized`` (:data:`EQUAL_TERMS`, ``hc-search``, its
  default spec); on block Rayleigh fading without CSI the pilot receiver of decentralized HC (2 Phase)
  (:data:`PILOT_EQUAL_TERMS`); on the BSC and BEC HC (Bits) (:data:`BINARY_EQUAL_TERMS`); none on fast
  fading without CSI, where every heuristic is refused;
* a reference, :data:`SHARED_REFERENCE`: HC (2 Phase) with the paper's shared knowledge (``hc-2phase``: the
  scout knows the gain the guide used, the guide reads the scout's belief), which shows what that knowledge
  buys and is not on equal terms with a learned model; where it refuses the channel (no CSI, binary
  channels) it is skipped, and the record and card say why.

The records keep one set of keys on every channel: ``hc_search_*`` is the comparison on equal terms (its
``hc_search_spec`` names the scheme played) and ``hc_2phase_*`` the shared-knowledge reference; a skipped
one has its spec and ``<prefix>_skipped`` (the reason) and no numbers. A row off AWGN adds ``channel`` (and
``pb`` on a binary channel); an AWGN row's record is what it always was.

A model "beats" a heuristic significantly when the upper end of its 95 % Wilson interval is below the
heuristic's P_fail on those episodes. Prints one JSON object per model and a Markdown table
(``--markdown F`` writes it atomically); ``--readmes`` writes the ``README.md`` of each folder whose
``final_model.zip`` is listed (its model card, :func:`folder_readme`).

A model's evaluation is reused, not recomputed, only while it provably still holds: a saved record (the
training run's ``final_eval.json``, or an entry of the folder's ``heldout_evaluations.json``, where this
command keeps what it computes) is reused when it was made on the same episodes (stream, count), at the
same game point and options, of a checkpoint with the same SHA-256, by the same
:data:`effcomm.evaluation.EVALUATION_VERSION`. Anything else is evaluated again (and kept). A
``final_eval.json`` written before checkpoint digests were kept has no digest: it is reused only with
``--trust-legacy``, and the card says so. ``--recompute`` evaluates everything again. The heuristics have no
checkpoint and cost seconds: they are evaluated on every run, once per (spec, point, stream, episodes).

A model selected on stream ``seed + 3_000_000`` (the earlier zoo snapshot's stage-2 selection did that)
must not be judged on it: ``--stream-offset`` picks another stream for such rows (the table says which).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from agents.train import HELDOUT_STREAM_OFFSET, PROJECT_ROOT
from effcomm.channel import channel_class, make_channel
from effcomm.curves import ZooRow, channel_refusal, read_zoo_index, sends_bits, zoo_channel
from effcomm.provenance import describe, evaluation_stamp, sha256_file

INDEX = PROJECT_ROOT / "runs" / "zoo" / "index.csv"
#: Index ``algo`` → the learner's name in folder READMEs.
ALGO_TITLES = {"rmaddpg": "R-MADDPG", "recurrentppo": "RecurrentPPO (sb3-contrib)"}
#: A zoo folder's store of the held-out evaluations this command computed (``{"evaluations": [...]}``).
CACHE_NAME = "heldout_evaluations.json"
#: The card's words for a ``final_eval.json`` without a checkpoint digest, reused with ``--trust-legacy``.
LEGACY_NOTE = "evaluation recorded before checkpoint digests were kept"
#: The comparison on equal terms: HC (Search) with ``info=decentralized`` (the spec's default), the best
#: heuristic whose halves read only their own agent's observations (docs/results/heuristics).
EQUAL_TERMS = "hc-search"
#: The comparison on equal terms on block Rayleigh fading without CSI: decentralized HC (2 Phase) with the
#: pilot receiver (8 pilot steps, an MMSE estimate of the episode's gain; effcomm.heuristics.halves).
PILOT_EQUAL_TERMS = "hc-2phase:info=decentralized,pilot=8"
#: The comparison on equal terms on the BSC and BEC: HC (Bits), decentralized (effcomm.heuristics.binary).
BINARY_EQUAL_TERMS = "hc-bits"
#: The reference with the paper's shared knowledge: HC (2 Phase), ``info=shared`` (the spec's default).
SHARED_REFERENCE = "hc-2phase"
#: Record-key prefixes of the two roles: the comparison on equal terms (named for AWGN's scheme, on every
#: channel; ``hc_search_spec`` names the scheme played) and the shared-knowledge reference.
EQUAL_PREFIX, SHARED_PREFIX = "hc_search", "hc_2phase"
#: Record keys of the two heuristics (``<prefix>_failures``, ``<prefix>_p_fail``, ...), by AWGN's spec.
PREFIXES = {EQUAL_TERMS: EQUAL_PREFIX, SHARED_REFERENCE: SHARED_PREFIX}
#: Column titles of the heuristics, by spec.
TITLES = {
    EQUAL_TERMS: "HC (Search), decentralized",
    SHARED_REFERENCE: "HC (2 Phase), shared knowledge (reference)",
    PILOT_EQUAL_TERMS: "HC (2 Phase), decentralized, pilot receiver",
    BINARY_EQUAL_TERMS: "HC (Bits), decentralized",
}


def equal_terms(config: Any) -> str | None:
    """The spec of the comparison on equal terms on a config's channel: the best heuristic whose halves
    share nothing beyond the channel that runs there (docs/channels.md, docs/results/heuristics), or None
    where none runs (fast Rayleigh fading without CSI; a binary channel whose errors HC (Bits) has no
    receiver for, such as the Z channel).

    :param config: the row's :class:`~effcomm.envs.config.GuideScoutConfig`.
    """
    channel = make_channel(config)
    if sends_bits(config):
        return BINARY_EQUAL_TERMS if channel.bit_errors else None
    if channel.fading is not None and not channel.csi:
        return PILOT_EQUAL_TERMS if channel.fading == "block" else None
    return EQUAL_TERMS


def title(spec: str | None) -> str:
    """A heuristic's column title (:data:`TITLES`; the spec itself for another one, "none" for None)."""
    if spec is None:
        return "no decentralized heuristic"
    return TITLES.get(spec, f"`{spec}`")


def channel_mismatch(row: ZooRow, env: dict[str, Any], stored: dict[str, Any] | None) -> str | None:
    """Why an index row's ``channel`` is not the channel its model was trained on, or None where it is:
    the channel of its run's ``config.yml`` (``env``) and the one the checkpoint stores (its policy
    kwargs' ``channel``, :func:`effcomm.torch_channel.channel_spec`; None, as every checkpoint made
    before channels were named: AWGN) must both be the row's in name, fading, CSI and bits (``pb``, like
    the SNR, is the row's operating point and may differ).

    :param row: the index row. :param env: its run's ``config.yml`` ``env``. :param stored: the
        checkpoint's ``channel`` keyword, or None.
    """
    from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig

    trained = zoo_channel(GuideScoutConfig(**{key: env[key] for key in CHANNEL_FIELDS if key in env}))
    spec = dict(stored or {"name": "awgn"})
    kept = zoo_channel(GuideScoutConfig(channel=spec.pop("name"), **spec))
    wrong = [
        f"{what} is {name}"
        for what, name in (("config.yml's env", trained), ("the checkpoint's channel", kept))
        if name != row.channel
    ]
    if not wrong:
        return None
    point = f"pb {row.pb:g}" if row.pb is not None else f"{row.snr_db:g} dB"
    return f"index row {row.listed} ({point}): channel {row.channel}, but {', '.join(wrong)}"


def stored_channel(checkpoint: Path) -> dict[str, Any] | None:
    """The ``channel`` a Stable-Baselines3 checkpoint's policy kwargs hold (None: none, an AWGN policy),
    read from the zip's ``data`` without loading the model.

    :param checkpoint: the ``.zip``. :raises ValueError: not a readable checkpoint (one line).
    """
    import zipfile

    try:
        with zipfile.ZipFile(checkpoint) as archive:
            data = json.loads(archive.read("data").decode("utf-8"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{checkpoint}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    kwargs = data.get("policy_kwargs")
    channel = kwargs.get("channel") if isinstance(kwargs, dict) else None
    return dict(channel) if isinstance(channel, dict) else None


def same_point(saved: dict[str, Any], config: Any) -> bool:
    """Whether a saved evaluation's ``config`` is the game of ``config``: a fixed SNR (an SNR-conditioned
    run's final evaluation drew the SNR per episode; a row is one fixed SNR), the same channel and channel
    parameters (a record without them is AWGN's), the same SNR (``pb`` instead on a binary channel, which
    has no SNR), steps_max and context, and every other option the record names equal to the config's.

    :param saved: a record's ``config``. :param config: a :class:`~effcomm.envs.config.GuideScoutConfig`.
    """
    from effcomm.envs.config import CHANNEL_FIELDS, config_columns

    if saved.get("snr_db_range") is not None or not saved:
        return False
    want = config.to_dict()
    theirs, mine = config_columns({k: saved[k] for k in CHANNEL_FIELDS if k in saved}), config_columns(want)
    if any(theirs[key] != mine[key] for key in CHANNEL_FIELDS):
        return False
    binary = sends_bits(config)
    if (
        (not binary and float(saved.get("snr_db", float("nan"))) != float(want["snr_db"]))
        or int(saved.get("steps_max", -1)) != int(want["steps_max"])
        or bool(saved.get("context")) != bool(want["context"])
    ):
        return False
    skip = ("snr_db", "steps_max", "context", "snr_db_range", *CHANNEL_FIELDS)
    others = (key for key in want if key not in skip)
    return all(saved[key] == want[key] for key in others if key in saved)


def _same_evaluation(record: dict[str, Any], stream: int, episodes: int, config: Any) -> bool:
    return (
        record.get("seed") == stream
        and record.get("episodes") == episodes
        and same_point(record.get("config") or {}, config)
    )


def _current(record: dict[str, Any], digest: str) -> bool:
    from effcomm.evaluation import EVALUATION_VERSION

    return (
        record.get("checkpoint_sha256") == digest and record.get("evaluation_version") == EVALUATION_VERSION
    )


def cached_evaluations(folder: Path) -> list[dict[str, Any]]:
    """The records of ``folder``'s :data:`CACHE_NAME` (none if it has none). :param folder: a run folder."""
    path = folder / CACHE_NAME
    if not path.is_file():
        return []
    return list(json.loads(path.read_text()).get("evaluations") or [])


def store_evaluation(folder: Path, record: dict[str, Any]) -> None:
    """Keep ``record`` in ``folder``'s :data:`CACHE_NAME`, in place of any record of the same checkpoint
    name on the same episodes and point (which it supersedes). :param folder: the checkpoint's folder.
    :param record: an evaluation with its :func:`~effcomm.provenance.evaluation_stamp` and ``checkpoint``."""
    from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig
    from effcomm.io import atomic_write_text

    point = record["config"]
    channel = {key: point[key] for key in CHANNEL_FIELDS if key in point}
    config = GuideScoutConfig(
        snr_db=point["snr_db"], steps_max=point["steps_max"], context=point["context"], **channel
    )
    kept = [
        r
        for r in cached_evaluations(folder)
        if not (
            r.get("checkpoint") == record["checkpoint"]
            and _same_evaluation(r, record["seed"], record["episodes"], config)
        )
    ]
    kept.append(record)
    kept.sort(
        key=lambda r: (
            str(r.get("checkpoint")),
            r["config"]["snr_db"],
            r["config"]["steps_max"],
            not r["config"]["context"],
            r["seed"],
            r["episodes"],
        )
    )
    atomic_write_text(folder / CACHE_NAME, json.dumps({"evaluations": kept}, indent=2) + "\n")


def saved_result(
    model: Path, stream: int, episodes: int, config: Any, *, trust_legacy: bool = False
) -> dict[str, Any] | None:
    """A saved evaluation of ``model`` that still holds for these episodes and this point, else None.

    Looked up first in the folder's :data:`CACHE_NAME`, then in the training run's ``final_eval.json`` (a
    ``final_model.zip`` only). A record holds when its stream, episode count and game point match
    (:func:`same_point`), its ``checkpoint_sha256`` is the file's SHA-256 and its ``evaluation_version``
    is :data:`effcomm.evaluation.EVALUATION_VERSION`. A ``final_eval.json`` without a digest (written
    before digests were kept) is reused only with ``trust_legacy``. The returned dict is the record plus
    ``source`` (the file it came from) and ``legacy`` (reused on trust).

    :param model: the checkpoint. :param stream: episode stream. :param episodes: episode count.
    :param config: the row's :class:`~effcomm.envs.config.GuideScoutConfig`.
    :param trust_legacy: reuse a digest-less ``final_eval.json``.
    """
    if not model.is_file():
        return None
    digest = sha256_file(model)
    for record in cached_evaluations(model.parent):
        if (
            record.get("checkpoint") == model.name
            and _same_evaluation(record, stream, episodes, config)
            and _current(record, digest)
        ):
            return {**record, "source": CACHE_NAME, "legacy": False}
    saved = model.parent / "final_eval.json"
    if model.name != "final_model.zip" or not saved.is_file():
        return None
    data: dict[str, Any] = json.loads(saved.read_text())
    if not _same_evaluation(data, stream, episodes, config):
        return None
    if "checkpoint_sha256" in data or "evaluation_version" in data:
        return {**data, "source": "final_eval.json", "legacy": False} if _current(data, digest) else None
    return {**data, "source": "final_eval.json", "legacy": True} if trust_legacy else None


def evaluate_model(model: Path, config: Any, episodes: int, stream: int, workers: int) -> dict[str, Any]:
    """Evaluate ``model`` afresh and keep the record, stamped with its digest, the evaluator's version,
    the hardware, the date and the commit, in the folder's :data:`CACHE_NAME`.

    :param model: the checkpoint. :param config: the game. :param episodes: how many.
    :param stream: the episode stream. :param workers: processes.
    """
    from agents.train import provenance
    from effcomm.evaluation import failure_probability

    result = failure_probability(str(model), config, episodes, stream, workers=workers).to_dict()
    code = provenance()
    record = {
        **result,
        "policy": f"{model.parent.name}/{model.name}",
        "checkpoint": model.name,
        **evaluation_stamp(model),
        "commit": code["commit"],
        "dirty": code["dirty"],
    }
    store_evaluation(model.parent, record)
    return {**record, "source": CACHE_NAME, "legacy": False}


BaselineKey = tuple[str, str, int, int]


def heuristic_result(
    spec: str,
    config: Any,
    episodes: int,
    stream: int,
    workers: int,
    baselines: dict[BaselineKey, dict[str, Any]],
) -> dict[str, Any]:
    """The heuristic ``spec`` on ``episodes`` episodes of ``stream`` at ``config``, evaluated once per
    (spec, point, stream, episodes) in a process: ``baselines`` keeps what was computed.

    The record is the evaluator's result, its :func:`~effcomm.provenance.evaluation_stamp` and
    ``shared_knowledge``: what the scheme's halves share beyond the channel (``""``: nothing,
    :func:`effcomm.policies.shared_knowledge`).

    :param spec: a heuristic's policy spec. :param config: the game. :param episodes: how many.
    :param stream: the episode stream. :param workers: processes. :param baselines: the cache, filled in.
    """
    from effcomm.evaluation import failure_probability
    from effcomm.policies import make_policy, shared_knowledge

    key = (spec, json.dumps(config.to_dict(), sort_keys=True), stream, episodes)
    if key not in baselines:
        result = failure_probability(spec, config, episodes, stream, workers=workers).to_dict()
        shared = shared_knowledge(make_policy(spec))
        baselines[key] = {**result, **evaluation_stamp(None), "shared_knowledge": shared}
    return baselines[key]


def compare(
    row: ZooRow,
    episodes: int,
    offset: int,
    recompute: bool,
    workers: int,
    *,
    trust_legacy: bool = False,
    baselines: dict[BaselineKey, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """One model, on its row's channel, against the best decentralized heuristic that runs there
    (:func:`equal_terms`, on equal terms) and HC (2 Phase) with the paper's shared knowledge
    (:data:`SHARED_REFERENCE`, a reference) on the held-out episodes of its row.

    The record's keys: the model's ``failures``, ``p_fail``, ``ci95``; per heuristic (prefix
    ``hc_search`` for the comparison on equal terms, ``hc_2phase`` for the reference) ``_spec``,
    ``_failures``, ``_p_fail``, ``_ci95``, ``_info`` (``"decentralized"`` or ``"shared"``),
    ``_evaluation`` and ``beats_<prefix>`` (the model's 95 % Wilson upper end below the heuristic's
    P_fail); a heuristic that does not run on the channel has only ``_spec`` and ``_skipped`` (why). A row
    off AWGN adds ``channel`` and, on a binary channel, ``pb`` (its ``snr_db`` is None there).

    :param row: an index row (:func:`effcomm.curves.read_zoo_index`). :param episodes: held-out episodes.
    :param offset: stream offset. :param recompute: evaluate even where a saved record holds.
    :param workers: processes. :param trust_legacy: reuse a digest-less ``final_eval.json``
        (:func:`saved_result`). :param baselines: heuristic results already computed by this process
        (:func:`heuristic_result`); filled in.
    :raises ValueError: if the comparison on equal terms turns out to assume shared knowledge.
    """
    model = Path(row.path)
    config = row.config()
    stream = row.seed + offset
    mine = None if recompute else saved_result(model, stream, episodes, config, trust_legacy=trust_legacy)
    if mine is None:
        mine = evaluate_model(model, config, episodes, stream, workers)
    baselines = {} if baselines is None else baselines
    awgn = config.channel == "awgn"
    binary = sends_bits(config)
    record: dict[str, Any] = {
        "path": row.listed,
        "algo": row.algo,
        "recipe": row.recipe,
        "kind": row.kind,
        "seed": row.seed,
        **({} if awgn else {"channel": zoo_channel(config)}),
        "snr_db": None if binary else config.snr_db,
        **({"pb": config.pb} if binary else {}),
        "steps_max": config.steps_max,
        "context": config.context,
        "stream": stream,
        "episodes": episodes,
        "failures": mine["failures"],
        "p_fail": mine["p_fail"],
        "ci95": mine["ci95"],
    }
    equal = EQUAL_TERMS if awgn else equal_terms(config)
    for prefix, spec in ((EQUAL_PREFIX, equal), (SHARED_PREFIX, SHARED_REFERENCE)):
        why = None if awgn else _refusal(spec, config)
        if why is not None:
            record |= {f"{prefix}_spec": spec, f"{prefix}_skipped": why}
            continue
        assert spec is not None
        hc = heuristic_result(spec, config, episodes, stream, workers, baselines)
        if prefix == EQUAL_PREFIX and hc["shared_knowledge"]:
            raise ValueError(f"{spec} assumes shared knowledge ({hc['shared_knowledge']}), not equal terms")
        record |= {
            f"{prefix}_spec": spec,
            f"{prefix}_info": "shared" if hc["shared_knowledge"] else "decentralized",
            f"{prefix}_failures": hc["failures"],
            f"{prefix}_p_fail": hc["p_fail"],
            f"{prefix}_ci95": hc["ci95"],
            f"beats_{prefix}": mine["ci95"][1] < hc["p_fail"],
            f"{prefix}_evaluation": {
                key: hc.get(key)
                for key in ("evaluation_version", "hardware", "evaluated", "shared_knowledge")
            },
        }
    record["evaluation"] = {
        key: mine.get(key)
        for key in (
            "source",
            "legacy",
            "checkpoint_sha256",
            "evaluation_version",
            "hardware",
            "evaluated",
            "commit",
            "dirty",
        )
    }
    return record


def _refusal(spec: str | None, config: Any) -> str | None:
    """Why a heuristic is not played on a row's channel (:func:`effcomm.curves.channel_refusal`), or None."""
    if spec is None:
        return f"no decentralized heuristic runs on the {_describe(config)} channel"
    return channel_refusal(spec, config)


def _describe(config: Any) -> str:
    """The channel in words (``rayleigh (fast, no CSI)``; on a binary channel with its ``pb``)."""
    return make_channel(config).describe()


def _verdict(result: dict[str, Any], prefix: str) -> str:
    """``yes`` / ``no`` (the model beats the heuristic of ``prefix``), or ``—`` where it was not played."""
    beats = result.get(f"beats_{prefix}")
    return "—" if beats is None else "yes" if beats else "no"


def _heuristic_cell(result: dict[str, Any], prefix: str) -> str:
    if result.get(f"{prefix}_p_fail") is None:
        return "not run"
    return f"{result[prefix + '_p_fail']:.2e} ({result[prefix + '_failures']})"


def _point_cell(result: dict[str, Any]) -> str:
    """A record's operating point in words: ``-3 dB`` or ``pb 0.05``."""
    return f"pb {result['pb']:g}" if result.get("pb") is not None else f"{result['snr_db']:g} dB"


def markdown(results: list[dict[str, Any]]) -> str:
    """The results as a Markdown table: the model, then the best decentralized heuristic on the same
    episodes (the comparison on equal terms), then HC (2 Phase) with shared knowledge (a reference). With
    a row off AWGN the table adds each row's channel, its point is the SNR or ``pb``, and the comparison
    on equal terms names its spec in each cell (it differs by channel).

    :param results: outputs of :func:`compare`."""
    if any("channel" in r for r in results):
        return _markdown_channels(results)
    equal, shared = TITLES[EQUAL_TERMS], TITLES[SHARED_REFERENCE]
    lines = [
        "| model | recipe | kind | seed | SNR (dB) | steps_max | held-out stream | P_fail (failures) "
        f"| 95 % CI | {equal} | beats {equal} | {shared} | beats HC (2 Phase), shared knowledge |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lo, hi = r["ci95"]
        lines.append(
            f"| `{r['path']}` | {r.get('recipe', '')} | {r['kind']} | {r['seed']} | {r['snr_db']:g} | "
            f"{r['steps_max']} | {r['stream']} ({r['episodes']:,} ep.) | "
            f"{r['p_fail']:.2e} ({r['failures']}) | [{lo:.2e}, {hi:.2e}] | "
            f"{_heuristic_cell(r, EQUAL_PREFIX)} | {_verdict(r, EQUAL_PREFIX)} | "
            f"{_heuristic_cell(r, SHARED_PREFIX)} | {_verdict(r, SHARED_PREFIX)} |"
        )
    return "\n".join(lines) + "\n"


def _markdown_channels(results: list[dict[str, Any]]) -> str:
    """:func:`markdown` for results of several channels."""
    shared = TITLES[SHARED_REFERENCE]
    lines = [
        "| model | channel | recipe | kind | seed | point | steps_max | held-out stream | P_fail (failures) "
        "| 95 % CI | best decentralized heuristic on the channel (spec) | beats it "
        f"| {shared} | beats HC (2 Phase), shared knowledge |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lo, hi = r["ci95"]
        spec = r.get(f"{EQUAL_PREFIX}_spec")
        lines.append(
            f"| `{r['path']}` | {r.get('channel', 'awgn')} | {r.get('recipe', '')} | {r['kind']} | "
            f"{r['seed']} | {_point_cell(r)} | {r['steps_max']} | {r['stream']} ({r['episodes']:,} ep.) | "
            f"{r['p_fail']:.2e} ({r['failures']}) | [{lo:.2e}, {hi:.2e}] | "
            + (f"`{spec}`: " if spec else "")
            + f"{_heuristic_cell(r, EQUAL_PREFIX)} | {_verdict(r, EQUAL_PREFIX)} | "
            f"{_heuristic_cell(r, SHARED_PREFIX)} | {_verdict(r, SHARED_PREFIX)} |"
        )
    return "\n".join(lines) + "\n"


def earlier_legs(cfg: dict[str, Any]) -> list[str]:
    """README lines on the interrupted legs of a run resumed in its own folder (``earlier`` in its
    config.yml), oldest first; none for a run made in one go. :param cfg: the run's config.yml."""
    legs = cfg.get("earlier") or []
    if not legs:
        return []
    lines = [
        f"The run was made in {len(legs) + 1} legs; the command and time above are the last one's, which "
        f"went on from `{cfg.get('resume')}` (training stream from episode {cfg.get('train_stream_start')}, "
        "the replay buffer refilled first). Before it:",
        "",
    ]
    for leg in legs:
        lines.append(
            f"* started {leg.get('started')} at commit `{leg.get('commit')}`"
            + (" (uncommitted changes)" if leg.get("dirty") else "")
            + f", training stream from episode {leg.get('train_stream_start')}, "
            f"{hardware_text(leg.get('hardware'))}: "
            f"`.venv/bin/{leg.get('command')}`"
        )
    return [*lines, ""]


def hardware_text(hw: dict[str, Any] | None) -> str:
    """``"hardware: AMD EPYC 7B13, 2 cores (x86_64)"``, or ``"hardware not recorded"``.

    :param hw: a :func:`effcomm.provenance.hardware` record, or None."""
    return f"hardware: {describe(hw)}" if hw else describe(hw)


def record_note(evaluation: dict[str, Any] | None) -> str:
    """How a held-out number of a card was obtained, in words: which file keeps it, when, at which commit
    and on which hardware it was evaluated, and whether its checkpoint digest was checked.

    :param evaluation: a :func:`compare` output's ``evaluation``.
    """
    ev = evaluation or {}
    source = ev.get("source")
    if source is None:
        return "origin not recorded"
    if ev.get("legacy"):
        return (
            f"`{source}`, written by the training run at its end; {LEGACY_NOTE} (reused as recorded, "
            f"`--trust-legacy`); {hardware_text(ev.get('hardware'))}"
        )
    where = (
        "written by the training run at its end"
        if source == "final_eval.json"
        else "kept by `agents.zoo_report`"
    )
    commit = (
        f" at commit `{ev['commit']}`" + (" (uncommitted changes)" if ev.get("dirty") else "")
        if ev.get("commit")
        else ""
    )
    return (
        f"`{source}`, {where}; evaluated {str(ev.get('evaluated'))[:10]}{commit}, evaluation version "
        f"{ev.get('evaluation_version')}, checkpoint SHA-256 checked; "
        f"{hardware_text(ev.get('hardware'))}"
    )


def _channel_flags(config: Any) -> str:
    """The ``effcomm eval`` flags of a config's channel: ``--channel rayleigh --fading block --no-csi``,
    ``--channel bsc --bits 8 --pb 0.05`` (none on AWGN). :param config: the game."""
    if config.channel == "awgn":
        return ""
    flags = [f"--channel {config.channel}"]
    for name in channel_class(config.channel).parameters:  # the config's flags (effcomm.arguments)
        value, flag = getattr(config, name), "--" + name.replace("_", "-")
        if isinstance(value, bool):  # a switch: only where it is off its default (--no-csi)
            default = getattr(type(config)(), name)
            flags += [] if value == default else [("--no-" if default else "--") + name.replace("_", "-")]
        else:
            flags.append(f"{flag} {value:g}" if isinstance(value, float) else f"{flag} {value}")
    return " ".join(flags)


def _channel_intro(config: Any, comparison: dict[str, Any]) -> str:
    """The card's words on the two heuristics of a model off AWGN (after "listed at in the "): which
    scheme is the comparison on equal terms on its channel, and whether the shared-knowledge reference
    runs there.

    :param config: the model's channel (its config.yml). :param comparison: one :func:`compare` output.
    """
    from effcomm.curves import channel_words

    spec = comparison.get(f"{EQUAL_PREFIX}_spec")
    equal = (
        f"On equal terms: none ({comparison[EQUAL_PREFIX + '_skipped']})."
        if f"{EQUAL_PREFIX}_skipped" in comparison
        else f"On equal terms: {title(spec)} (`{spec}`), the best heuristic whose guide and scout read only "
        "their own observations that runs on this channel, as this model's do."
    )
    shared = (
        f" The reference with the paper's shared knowledge, HC (2 Phase) (`{SHARED_REFERENCE}`), is not "
        f"played: {comparison[SHARED_PREFIX + '_skipped']}."
        if f"{SHARED_PREFIX}_skipped" in comparison
        else " As a reference, not on equal terms: HC (2 Phase) with the paper's shared knowledge "
        f"(`{SHARED_REFERENCE}`: the scout knows the gain the guide used, the guide reads the scout's "
        "belief), which shows what that knowledge buys."
    )
    return (
        f"index, on the model's channel ({channel_words(config)}), and the heuristics on the same episodes. "
        + equal
        + shared
        + " \"beats\" = the upper end of the model's 95 % Wilson interval below the heuristic's P_fail:"
    )


def _kept(path: Path) -> bool:
    """Whether a run's file is there and kept with it: not ignored by git (a card lists what a clone has;
    outside a checkout, whatever is there)."""
    import subprocess

    if not path.exists():
        return False
    try:
        ignored = subprocess.run(
            ["git", "check-ignore", "-q", str(path)], cwd=PROJECT_ROOT, capture_output=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return True
    return ignored.returncode != 0  # 0: ignored; 1: not ignored; 128: not a checkout


def folder_readme(run_dir: Path, comparisons: list[dict[str, Any]] | None = None) -> str:
    """A zoo folder's model card, written from its own files (config.yml, the checkpoint,
    warm_start_evaluations.csv, evaluations.csv, final_eval.json) and, if given, the held-out comparisons
    with the best decentralized heuristic (on equal terms) and HC (2 Phase) with shared knowledge (a
    reference): one per index row of the model, i.e. per point it is used at (the point it was
    trained for first). It states what the model is, the command, commit, dates and hardware of its
    training (``hardware`` in config.yml; "hardware not recorded" without), and for every held-out number
    where it was recorded, when and on which hardware.

    :param run_dir: the run folder. :param comparisons: the folder's rows' outputs of :func:`compare`.
    """
    import yaml

    from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig

    comparisons = comparisons or []
    cfg = yaml.safe_load((run_dir / "config.yml").read_text())
    env = cfg["env"]
    channel = GuideScoutConfig(**{key: env[key] for key in CHANNEL_FIELDS if key in env})
    awgn, binary = channel.channel == "awgn", sends_bits(channel)
    rel = run_dir.resolve()
    rel = rel.relative_to(PROJECT_ROOT) if rel.is_relative_to(PROJECT_ROOT) else rel
    learner = ALGO_TITLES.get(str(cfg.get("algo")), str(cfg.get("algo")))
    recipes = sorted({str(c["recipe"]) for c in comparisons if c.get("recipe")})
    recipe = f", recipe `{recipes[0]}`" if len(recipes) == 1 else ""
    snr_range = env.get("snr_db_range")
    snr_text = (
        f"SNR {env['snr_db']:g} dB"
        if snr_range is None
        else f"SNR drawn per episode from [{snr_range[0]:g}, {snr_range[1]:g}) dB and observed"
    )
    if binary:  # no SNR: the channel with its pb
        snr_text = f"{_describe(channel)} channel"
    elif not awgn:
        snr_text = f"{_describe(channel)} channel, average {snr_text}"
    checkpoint = run_dir / "final_model.zip"
    digest = sha256_file(checkpoint) if checkpoint.is_file() else None
    threads = cfg.get("threads")
    kept = (cfg.get("warm_start") or {}).get("kept")
    what = (
        "the model at the end of training (`kind` `final` in `runs/zoo/index.csv`; no snapshot was picked)"
        if not kept
        else "the model at the end of training, whose actors are those of the warm start's best evaluation "
        f"on the in-training evaluation set (`warm_start_keep: best`: update {kept['warm_updates']}, P_fail "
        f"{float(kept['p_fail']):.3g} of {kept['episodes']} episodes of stream seed + 2·10⁶; `kind` "
        "`selected` in `runs/zoo/index.csv`; the held-out episodes below took no part in the choice)"
    )
    lines = [
        f"# {learner}, {cfg['env_id']} ({snr_text}, steps_max {env['steps_max']}, "
        f"context {str(env['context']).lower()}), seed {cfg['seed']}{recipe}",
        "",
        f"The final model of a training run of {learner}"
        + (f" with recipe `{recipes[0]}`" if len(recipes) == 1 else "")
        + f": environment `{cfg['env_id']}`, {snr_text}, steps_max {env['steps_max']}, context "
        f"{str(env['context']).lower()}, training seed {cfg['seed']}. `final_model.zip` is {what}"
        + (f", SHA-256 `{digest}`." if digest else "."),
        "",
        "## Training",
        "",
        "Made by the project's own command, from the project root, as `config.yml` records it:",
        "",
        "```bash",
        f".venv/bin/{cfg['command']}",
        "```",
        "",
        f"Code: commit `{cfg.get('commit')}`"
        + (
            f", with uncommitted changes in {', '.join(cfg.get('dirty_files') or [])}"
            if cfg.get("dirty")
            else ""
        )
        + f"; started {cfg.get('started')}, wall time {cfg.get('wall_seconds')} s, {threads} torch "
        f"thread(s); {hardware_text(cfg.get('hardware'))}.",
        "",
        *earlier_legs(cfg),
    ]
    # the point it was trained for (none for an SNR-conditioned model: its rows are in SNR order)
    axis = "pb" if binary else "snr_db"
    trained = (float(env[axis]), int(env["steps_max"])) if snr_range is None else None
    comparisons = sorted(
        comparisons, key=lambda c: ((c[axis], c["steps_max"]) != trained, c[axis], c["steps_max"])
    )
    if comparisons:
        paths = sorted({str(c["path"]) for c in comparisons})
        notes: list[str] = []
        letters = []
        for c in comparisons:
            note = record_note(c.get("evaluation"))
            if note not in notes:
                notes.append(note)
            letters.append("abcdefghijklmnopqrstuvwxyz"[notes.index(note)])
        equal, shared = TITLES[EQUAL_TERMS], TITLES[SHARED_REFERENCE]
        intro = (
            "index, and two heuristics on the same episodes. On equal terms: HC (Search) with "
            f"`info=decentralized` (`{EQUAL_TERMS}`), the best heuristic whose guide and scout read only "
            "their own observations, as this model's do. As a reference, not on equal terms: HC (2 Phase) "
            f"with the paper's shared knowledge (`{SHARED_REFERENCE}`: the scout knows the gain the guide "
            'used, the guide reads the scout\'s belief), which shows what that knowledge buys. "beats" = '
            "the upper end of the model's 95 % Wilson interval below the heuristic's P_fail:"
        )
        first = "SNR (dB)"
        if not awgn:
            equal_spec = comparisons[0].get(f"{EQUAL_PREFIX}_spec")
            equal = title(equal_spec)
            intro = _channel_intro(channel, comparisons[0])
            first = "pb" if binary else "average SNR (dB)"
        lines += [
            "## Held-out evaluation",
            "",
            f"`python -m agents.zoo_report {' '.join(paths)}`: "
            f"{comparisons[0]['episodes']:,} episodes of stream {comparisons[0]['stream']} (training seed + "
            "3·10⁶, used by no training, selection or figure) at each point the model is listed at in the "
            + intro,
            "",
            f"| {first} | steps_max | failures | P_fail | 95 % CI | {equal}, same episodes | beats {equal} "
            f"| {shared}, same episodes | beats HC (2 Phase), shared knowledge | record |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c, letter in zip(comparisons, letters, strict=True):
            lo, hi = c["ci95"]
            where = " (trained here)" if (c[axis], c["steps_max"]) == trained else ""
            lines.append(
                f"| {c[axis]:g}{where} | {c['steps_max']} | {c['failures']} | {c['p_fail']:.2e} | "
                f"[{lo:.2e}, {hi:.2e}] | {_heuristic_cell(c, EQUAL_PREFIX)} | "
                f"**{_verdict(c, EQUAL_PREFIX)}** | {_heuristic_cell(c, SHARED_PREFIX)} | "
                f"{_verdict(c, SHARED_PREFIX)} | {letter} |"
            )
        lines += ["", "Records:", ""]
        lines += [
            f"* {letter}: {note}." for letter, note in zip("abcdefghijklmnopqrstuvwxyz", notes, strict=False)
        ]
        hc = [
            c.get(f"{prefix}_evaluation") or {}
            for c in comparisons
            for prefix in (EQUAL_PREFIX, SHARED_PREFIX)
            if f"{prefix}_skipped" not in c
        ]
        hc_hw = sorted({hardware_text(h.get("hardware")) for h in hc})
        hc_days = sorted({str(h.get("evaluated"))[:10] for h in hc if h.get("evaluated")})
        lines += [
            "",
            "The heuristics have no checkpoint and are evaluated afresh whenever the card is made"
            + (f"; this card's on {', '.join(hc_days)}" if hc_days else "")
            + f"; {'; '.join(hc_hw)}.",
            "",
        ]
    files = [
        "`config.yml` (env, hyperparameters, seed and streams, command, commit, versions)",
        "`final_model.zip` (the checkpoint)",
    ]
    if (run_dir / "final_eval.json").exists():
        files.append(
            "`final_eval.json` (the training run's evaluation of the final model on held-out episodes, "
            "stream seed + 3·10⁶)"
        )
    if (run_dir / CACHE_NAME).exists():
        files.append(
            f"`{CACHE_NAME}` (the held-out evaluations `agents.zoo_report` computed, each with its "
            "checkpoint SHA-256, evaluation version, date, commit and hardware)"
        )
    optional = (
        ("warm_start_evaluations.csv", "the warm start's evaluations on stream seed + 2·10⁶"),
        ("evaluations.csv", "in-training evaluations"),
        ("evaluations_abandoned.csv", "the evaluations of an interrupted leg after its last checkpoint"),
        ("scalars.csv", "every TensorBoard scalar"),
    )
    files += [f"`{name}` ({what})" for name, what in optional if _kept(run_dir / name)]
    if (run_dir / "tb_1").is_dir():
        files.append("`tb_1/` (TensorBoard events)")
    no_context = "" if env["context"] else " --no-context"
    point = f"--snr-db {env['snr_db']:g} "
    if not awgn:
        point = f"{_channel_flags(channel)} " + ("" if binary else point)
    lines += [
        "## Files",
        "",
        *[f"* {f}" for f in files],
        "",
        "## Use it",
        "",
        f"`effcomm eval --policy {rel}/final_model.zip {point}"
        f"--steps-max {env['steps_max']}{no_context} --episodes 100000 --seed {cfg['heldout_stream_seed']}` "
        "evaluates it on the held-out episodes of its training point"
        + (
            f" at a fixed SNR; `--snr-db-range {snr_range[0]:g} {snr_range[1]:g} --observe-snr` in place of "
            "`--snr-db` draws the SNR per episode as its training did (`final_eval.json`)"
            if snr_range is not None
            else ""
        )
        + "; `docs/zoo.md` shows how to load it in Python.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line; bad input → one line, exit status 2."""
    parser = argparse.ArgumentParser(prog="agents.zoo_report", description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="*", help="only these index paths (default: every row)")
    parser.add_argument("--episodes", type=int, default=100_000)
    parser.add_argument("--stream-offset", type=int, default=HELDOUT_STREAM_OFFSET)
    parser.add_argument("--recompute", action="store_true", help="evaluate even where a saved record holds")
    parser.add_argument(
        "--trust-legacy",
        action="store_true",
        help="reuse a final_eval.json written before checkpoint digests were kept (the card says so)",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--markdown", type=Path, default=None)
    parser.add_argument(
        "--readmes",
        action="store_true",
        help="write the README of each folder whose final_model.zip is listed",
    )
    args = parser.parse_args(argv)
    try:
        rows = read_zoo_index(INDEX, recipes=None, algos=None)
        if args.paths:
            unknown = sorted(set(args.paths) - {r.listed for r in rows})
            if unknown:
                raise ValueError(f"not in runs/zoo/index.csv: {', '.join(unknown)}")
            rows = [r for r in rows if r.listed in args.paths]
        import yaml

        for row in rows:  # each row on the channel its model was trained on
            env = yaml.safe_load((Path(row.path).parent / "config.yml").read_text())["env"]
            why = channel_mismatch(row, env, stored_channel(Path(row.path)))
            if why is not None:
                raise ValueError(why)
        if args.episodes < 1 or args.workers < 1:
            raise ValueError("--episodes and --workers must be >= 1")
        results = []
        baselines: dict[BaselineKey, dict[str, Any]] = {}
        for row in rows:
            result = compare(
                row,
                args.episodes,
                args.stream_offset,
                args.recompute,
                args.workers,
                trust_legacy=args.trust_legacy,
                baselines=baselines,
            )
            print(json.dumps(result), flush=True)
            results.append(result)
        if args.readmes:
            from effcomm.io import atomic_write_text

            # every folder's final_model.zip: the model at the end of training, whatever its kind says of
            # how its weights were chosen (a warm start that kept its best evaluation: selected)
            finals = sorted({r.listed for r in rows if Path(r.listed).name == "final_model.zip"})
            for path in finals:
                folder = (PROJECT_ROOT / path).parent
                mine = [r for r in results if r["path"] == path]
                atomic_write_text(folder / "README.md", folder_readme(folder, mine))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = markdown(results)
    print(table)
    if args.markdown is not None:
        from effcomm.io import atomic_write_text

        atomic_write_text(args.markdown, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
