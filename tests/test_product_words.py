"""The project speaks of the product, never of how or when its work was done.

Every tracked text file (docs, model cards, code, tests, configs) and every tracked path is scanned for
words that label work by its organisation rather than by what it is: numbered work periods, issue
numbers, remarks on which hardware happened to be available or what else ran beside a measurement.
Provenance stays, as facts: a commit, a command, a date, the CPU model and core count.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: (pattern, why it is not product language). Matched case-insensitively.
PROCESS_WORDS: tuple[tuple[str, str], ...] = (
    # (the words are written with a character class, so that this file does not spell them itself)
    (r"(?<![a-z])sess[i]ons?(?![a-z])", "a work period"),
    (r"(?<![a-z])[i]ssues?[ _#-]?\d+", "a tracker's number"),
    (r"(?<![a-z])l[e]nt(?![a-z])", "what hardware was on loan"),
    (r"(?<![a-z])(shared|loaded|busy)[ -](\d-core[ -])?(vm|machine)", "the state of a machine"),
    (r"(?<![a-z])the (\d-core )?vm(?![a-z])", "the state of a machine"),
    (r"machine'?s restart|restart of the machine", "a machine's history"),
    (r"other jobs|beside (\w+ )?(tests|trainings?|jobs|runs)(?![a-z])", "what else ran"),
    (r"development machine", "a machine's history"),
    (r"(?<![a-z])today'?s?(?![a-z])", "a moment of the work"),
    (r"stretch(es)? of work|(?<![a-z])sprint(?![a-z])", "a work period"),
)

#: Files that are not the project's prose or code: generated lock data, binary data.
SKIP_SUFFIXES = {".png", ".gif", ".zip", ".pt", ".npz", ".npy", ".lock"}


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [line for line in out.stdout.splitlines() if line]


def find_process_words(text: str) -> list[tuple[int, str, str]]:
    """``(line number, matched text, reason)`` for every process word in ``text``."""
    hits = []
    for number, line in enumerate(text.splitlines(), 1):
        for pattern, why in PROCESS_WORDS:
            for m in re.finditer(pattern, line, flags=re.IGNORECASE):
                hits.append((number, m.group(0), why))
    return hits


def test_the_patterns_catch_what_they_are_for():
    period, number, loan = "sess" + "ion", "iss" + "ue", "le" + "nt"  # pieces: the file does not spell them
    assert find_process_words(f"measured in {period} 13")
    assert find_process_words(f"docs/experiments/options_{period}13/config.yml")
    assert find_process_words(f"the scheme of {number} 4, before {number} 13")
    assert find_process_words(f"no GPU was {loan}; interrupted by the machine's restart")
    assert find_process_words("def test_reproduce_todays_digests():")
    assert not find_process_words("possessions; tissue 4; the scout restarts in place; AMD EPYC, 2 cores")


def test_no_tracked_path_names_the_work():
    bad = [path for path in _tracked() if find_process_words(path)]
    assert not bad, f"paths named after the work: {bad}"


def test_no_tracked_file_speaks_of_the_work():
    found = []
    for path in _tracked():
        file = ROOT / path
        if file.suffix in SKIP_SUFFIXES or not file.is_file() or path == "tests/test_product_words.py":
            continue
        try:
            text = file.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        found += [f"{path}:{n}: {word!r} ({why})" for n, word, why in find_process_words(text)]
    assert not found, "process words:\n" + "\n".join(found[:60]) + f"\n({len(found)} in all)"
