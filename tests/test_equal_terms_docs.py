"""Comparisons on equal terms in the README and the docs.

The learned agents read only their own observations; HC (MMSE) and HC (2 Phase) with their default
``info=shared`` (and ``hc-search:info=shared``) assume the paper's shared knowledge (the scout knows the gain
the guide used, the guide reads the scout's belief), and the channel-only converses (``effcomm.limits``)
bound schemes that use the channel alone. So a sentence or table row that compares a shared-knowledge
heuristic with a learned model or a converse must say that the heuristic has that knowledge. This test
finds every such sentence (a paragraph split at sentence ends; list items and table rows on their own; a
table's header together with its rows) that names a shared-knowledge heuristic, a learned model or a
converse, and a comparison (a table whose header names the heuristic beside rows naming a model is one), and
fails where it carries no shared-knowledge label.

Timing logs (``speed*.md``) compare wall times, which what a scheme knows does not change; they are left out.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: A heuristic with the paper's shared knowledge: HC (MMSE) / HC (2 Phase) unless marked decentralized (their
#: default is ``info=shared``), or any spec with ``info=shared``.
SHARED = re.compile(
    r"HC \((?:2 Phase|MMSE)\)(?!,? decentralized)"
    r"|hc-(?:2phase|mmse)(?![^\s`|]*info=decentralized)"
    r"|info=shared"
)
#: A learned model or a converse.
OTHER = re.compile(
    r"R-MADDPG|RecurrentPPO|\blearn(?:ed|er|ers)\b|converse|Fano|runs/zoo/|final_model|best_model"
    r"|(?<!CPU )\bmodels?\b",
    re.IGNORECASE,
)
#: Words of a comparison.
COMPARE = re.compile(
    r"\bagainst\b|\bbeats?\b|\bthan\b|\bcompar|\bvs\b|×|\bbetter\b|\bworse\b|\bbelow\b|\babove\b"
    r"|same episodes|\bsignificant|\bfactor\b|\bbehind\b|\bahead\b|\bfar from\b",
    re.IGNORECASE,
)
#: The label a shared-knowledge heuristic must carry in such a comparison.
LABEL = re.compile(r"shared[ -]knowledge|info=shared", re.IGNORECASE)
#: Where a sentence ends: after . ! ? ; followed by a capital, a bracket, emphasis or code.
SENTENCE_END = re.compile(r"(?<=[.!?;])\s+(?=[A-Z*(`\[])")
LIST_ITEM = re.compile(r"^\s*(?:[*-]|\d+\.)\s")


def units(text: str) -> list[tuple[int, str, bool]]:
    """The units a comparison is read in, each with its first line number and whether it is a side-by-side
    table: sentences of paragraphs and list items, table rows, and each table whose header names a
    shared-knowledge heuristic as its header line joined with its rows (so that the header is read with
    the rows naming models; such a table compares what it sets side by side). Fenced code is skipped.

    :param text: a Markdown file's text.
    """
    out: list[tuple[int, str, bool]] = []
    para: list[tuple[int, str]] = []
    table: list[tuple[int, str]] = []

    def flush() -> None:
        if para:
            for sentence in SENTENCE_END.split(" ".join(line for _, line in para)):
                out.append((para[0][0], sentence, False))
            para.clear()
        if table:
            out.extend((number, row, False) for number, row in table)
            header = table[0][1]
            if SHARED.search(header):  # the header's heuristic, with whatever the rows name
                out.append((table[0][0], header + " " + " ".join(row for _, row in table[1:]), True))
            table.clear()

    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            flush()
            fenced = not fenced
            continue
        if fenced:
            continue
        if line.lstrip().startswith("|"):
            if para:
                flush()
            table.append((number, line))
            continue
        if table:
            flush()
        if not line.strip() or line.lstrip().startswith("#") or LIST_ITEM.match(line):
            flush()
            if not line.strip():
                continue
        para.append((number, line.strip()))
    flush()
    return out


def unlabelled(text: str) -> list[tuple[int, str]]:
    """The units of ``text`` that compare a shared-knowledge heuristic with a learned model or a converse
    without a shared-knowledge label. :param text: a Markdown file's text."""
    found = []
    for number, unit, side_by_side in units(text):
        compared = side_by_side or COMPARE.search(unit)
        if SHARED.search(unit) and OTHER.search(unit) and compared and not LABEL.search(unit):
            found.append((number, unit))
    return found


def documents() -> list[Path]:
    """README.md and every Markdown file under docs/ except the timing logs."""
    docs = sorted(p for p in (ROOT / "docs").rglob("*.md") if not p.name.startswith("speed"))
    return [ROOT / "README.md", *docs]


@pytest.mark.parametrize(
    "old",
    [
        # wordings the docs used before they were restated on equal terms
        "every one of the three seeds' final models beats HC (2 Phase) significantly on 10⁵ episodes.",
        "| seed | final model, 10⁵ held-out episodes | HC (2 Phase), same | significant |",
        "So the learned curve of Fig. 1 beats HC (2 Phase) at every SNR where HC (2 Phase) fails measurably.",
        "The combined scheme against HC (2 Phase); the last column is the PPV meta-converse.",
        "R-MADDPG\n\n| recipe | P_fail | HC (2 Phase) |\n|---|---|---|\n| R-MADDPG | 1e-4 | 5e-4 |",
        "`python -m agents.zoo_report MODEL.zip` compares models with `hc-2phase` on held-out episodes.",
    ],
)
def test_the_old_wording_is_caught(old: str) -> None:
    assert unlabelled(old), old


@pytest.mark.parametrize(
    "fine",
    [
        "every final model beats HC (2 Phase) with the paper's shared knowledge on 10⁵ held-out episodes.",
        "| seed | final model | HC (Search), decentralized | HC (2 Phase), shared knowledge (reference) |",
        "The model beats HC (2 Phase), decentralized, on the same episodes.",
        "The model beats `hc-2phase:info=decentralized` and HC (MMSE), decentralized, on the same episodes.",
        "HC (Search) against HC (2 Phase) at 0 dB: 45×.",  # no learned model, no converse
        "R-MADDPG trains in 75 minutes; HC (2 Phase) is Algorithm 1.",  # no comparison
        "```\neffcomm eval --policy hc-2phase; effcomm eval --policy final_model.zip, compared\n```",
    ],
)
def test_labelled_or_unrelated_wording_passes(fine: str) -> None:
    assert not unlabelled(fine), fine


def test_a_sentence_is_read_across_wrapped_lines_and_ends_at_its_full_stop() -> None:
    text = "The model fails 1e-4 on the same\nepisodes as HC (2 Phase). HC (2 Phase) has shared knowledge."
    assert [n for n, _ in unlabelled(text)] == [1]
    assert not unlabelled("The model fails 1e-4. HC (2 Phase) fails 5e-4 with shared knowledge.")


@pytest.mark.parametrize("path", documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_comparison_with_a_shared_knowledge_heuristic_says_so(path: Path) -> None:
    bad = unlabelled(path.read_text(encoding="utf-8"))
    assert not bad, "\n".join(f"{path.relative_to(ROOT)}:{n}: {unit[:160]}" for n, unit in bad)
