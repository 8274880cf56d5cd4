"""docs/figures/: the committed Figs. 1-2 are `effcomm curves` output over the zoo index, in the README."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from effcomm.curves import CURVES_CSV_FIELDS, FIG1_SNRS, FIG2_STEPS

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
#: The heuristics of figures made before the ``info`` column, whose ``hc-search`` is the shared-knowledge
#: HC (Search) (then its default); later figures draw the Makefile's ``--policies`` (:func:`_drawn`).
OLD_HEURISTICS = ("hc-mmse", "hc-2phase", "hc-search")
LEARNED = ("rmaddpg", "rmaddpg-nocontext")
#: The zoo index's AWGN rows, those the AWGN figures draw (an index without a channel column is all AWGN).
INDEX = [
    row
    for row in csv.DictReader((ROOT / "runs" / "zoo" / "index.csv").open())
    if row.get("channel", "awgn") == "awgn"
]
#: Each figure's points (snr_db, steps_max).
POINTS = {
    "fig1.csv": sorted((snr, 45) for snr in FIG1_SNRS),
    "fig2.csv": sorted((0.0, steps) for steps in FIG2_STEPS),
}


def _rows(name: str) -> list[dict[str, str]]:
    with (FIGURES / name).open(newline="") as handle:
        return list(csv.DictReader(handle))


def _curves_words(flag: str) -> list[str]:
    """The words after ``flag`` in the Makefile's CURVES_ARGS (what ``make curves`` passes)."""
    line = next(s for s in (ROOT / "Makefile").read_text().splitlines() if s.startswith("CURVES_ARGS"))
    words = line.split()
    start = words.index(flag) + 1
    end = next((j for j in range(start, len(words)) if words[j].startswith("-")), len(words))
    return words[start:end]


def _info(spec: str) -> str:
    """A heuristic spec's ``info`` column: HC (Search) is decentralized unless ``info=shared``, the
    others shared unless ``info=decentralized``."""
    if "info=shared" in spec:
        return "shared"
    if "info=decentralized" in spec or spec.split(":")[0] == "hc-search":
        return "decentralized"
    return "shared"


def test_the_makefile_draws_both_information_structures_under_a_failure_target() -> None:
    drawn = _curves_words("--policies")
    assert {"hc-search", "hc-search:info=shared", "hc-2phase", "hc-2phase:info=decentralized"} <= set(drawn)
    assert {_info(spec) for spec in drawn} == {"shared", "decentralized"}
    assert _curves_words("--target-failures") == ["1000"]
    assert _curves_words("--min-episodes") == ["10000"] and _curves_words("--max-episodes") == ["1000000"]


@pytest.mark.parametrize("name, points", POINTS.items())
def test_figure_csv_has_every_scheme_at_every_point(name: str, points: list[tuple[float, int]]) -> None:
    """Either the figures made before the ``info`` column (10⁶ episodes a point, ``hc-search`` the
    shared-knowledge scheme) or those of ``make curves`` now (its schemes, ``info`` per scheme, the
    stopping rule's counts)."""
    rows = _rows(name)
    old = "info" not in rows[0]
    fields = [f for f in CURVES_CSV_FIELDS if f != "info"] if old else list(CURVES_CSV_FIELDS)
    assert rows and list(rows[0]) == fields
    heuristics = OLD_HEURISTICS if old else tuple(_curves_words("--policies"))
    assert {r["policy"] for r in rows} <= set(heuristics + LEARNED)
    for policy in heuristics:
        mine = sorted((float(r["snr_db"]), int(r["steps_max"])) for r in rows if r["policy"] == policy)
        assert mine == sorted(points), policy
        if not old:
            assert {r["info"] for r in rows if r["policy"] == policy} == {_info(policy)}, policy
    assert all(r["eval_seed"] == "0" for r in rows)
    for r in rows:
        episodes, failures = int(r["episodes"]), int(r["failures"])
        if old:
            assert episodes == 1_000_000
        else:
            assert 10_000 <= episodes <= 1_000_000 and (failures >= 1000 or episodes == 1_000_000), r
            assert r["info"] == ("" if r["policy"] in LEARNED else _info(r["policy"]))
        assert failures <= episodes and not Path(r["spec"]).is_absolute()
        if r["policy"] in LEARNED:  # one zoo index row: same model, point, seed and context
            match = [
                i
                for i in INDEX
                if i["path"] == r["spec"]
                and float(i["snr_db"]) == float(r["snr_db"])
                and int(i["steps_max"]) == int(r["steps_max"])
                and i["seed"] == r["seed"]
                and i["recipe"] == r["recipe"]
                and (i["context"] == "true") == (r["context"] == "True")
            ]
            assert len(match) == 1, r
            assert (r["policy"] == "rmaddpg") == (r["context"] == "True")


def test_pngs_exist_and_the_readme_shows_them() -> None:
    readme = (ROOT / "README.md").read_text()
    for name in ("fig1.png", "fig2.png"):
        assert (FIGURES / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"](docs/figures/{name})" in readme


def _drawn_recipes() -> list[str]:
    """The recipes ``make curves`` draws (its ``--zoo-recipe`` in the Makefile's CURVES_ARGS)."""
    return _curves_words("--zoo-recipe")


def test_the_figures_hold_every_model_of_the_drawn_recipes_at_their_points() -> None:
    """Not stale: each R-MADDPG index row of a recipe `make curves` draws, at a point of a figure, is in
    that figure's CSV (the redraw after the SNR-conditioned agent)."""
    recipes = _drawn_recipes()
    assert "default" in recipes and "snr-conditioned" in recipes, recipes
    for name, points in POINTS.items():
        drawn = {(r["spec"], float(r["snr_db"]), int(r["steps_max"]), r["recipe"]) for r in _rows(name)}
        wanted = {
            (i["path"], float(i["snr_db"]), int(i["steps_max"]), i["recipe"])
            for i in INDEX
            if i["algo"] == "rmaddpg"
            and i["recipe"] in recipes
            and (float(i["snr_db"]), int(i["steps_max"])) in points
        }
        assert wanted and wanted <= drawn, (name, sorted(wanted - drawn)[:5])
