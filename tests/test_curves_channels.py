"""``effcomm curves`` off AWGN: Rayleigh fading against the average SNR, the binary channels against pb.

Small worlds and a few hundred episodes, so every figure takes about a second. The binary channels have no
built-in scheme here, so a toy one (``toy-bits``, registered for the tests that need it) plays them: two
uses an axis, "move?" and "which way", so that with ``pb = 0`` every episode arrives.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from effcomm import curves, policies
from effcomm.cli import _FIG1_PBS, main
from effcomm.curves import (
    CURVES_CSV_FIELDS,
    FIG1_PBS,
    POINTS_DIR,
    channel_tag,
    curves_fields,
    figure_stem,
    make_curves,
)
from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation

SMALL = GuideScoutConfig(height=32, width=32, k=4.0)
FAST = SMALL.replace(channel="rayleigh")
SNRS = [-2.0, 0.0]
GRID: dict[str, Any] = dict(snrs=SNRS, steps_list=[10, 12], fig1_steps=10, fig2_snr=0.0, seed=1)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


class ToyBits:
    """A binary-channel toy: per axis one use says whether to move and one which way; the scout steps 1."""

    name = "toy-bits"

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        if config.channel not in ("bsc", "bec") or config.bits != 4:
            raise ValueError("toy-bits sends 4 bits a step: it runs on bsc or bec with bits=4 only")

    def guide(self, obs: GuideObservation) -> np.ndarray:
        dx, dy = obs.gx - obs.px, obs.gy - obs.py
        far = lambda d: np.where(np.abs(d) > 0.5, 1.0, -1.0)  # noqa: E731
        return np.stack([far(dx), np.sign(dx) + (dx == 0), far(dy), np.sign(dy) + (dy == 0)], axis=1)

    def scout(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        m = obs.mhat
        return (m[:, 0] > 0) * m[:, 1], (m[:, 2] > 0) * m[:, 3]

    def keep(self, mask: np.ndarray) -> None:
        pass


@pytest.fixture
def toy_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    policies.policy_names()  # the built-ins first, so the copy below holds them
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))
    policies.register_policy("toy-bits", ToyBits)


def test_the_file_names_say_the_channel_and_awgn_keeps_fig1() -> None:
    assert figure_stem(SMALL, 1) == "fig1" and figure_stem(SMALL, 2) == "fig2"
    assert channel_tag(FAST) == "rayleigh-fast-csi"
    assert channel_tag(FAST.replace(fading="block", csi=False)) == "rayleigh-block-nocsi"
    assert figure_stem(SMALL.replace(channel="bsc", bits=8), 1) == "fig1_bsc-8"
    assert figure_stem(SMALL.replace(channel="bec", bits=3), 2) == "fig2_bec-3"
    assert curves_fields(SMALL) == CURVES_CSV_FIELDS
    assert curves_fields(FAST) == (*CURVES_CSV_FIELDS, *CHANNEL_FIELDS)
    assert _FIG1_PBS == FIG1_PBS  # the CLI's help names the default grid


@pytest.mark.parametrize(
    ("kind", "rest"),
    [("bsc", ""), ("bsc", "x"), ("bec", "-4"), ("rayleigh", "fast"), ("rayleigh", "slow-csi")],
)
def test_a_tag_no_channel_makes_is_refused_by_its_class(kind: str, rest: str) -> None:
    from effcomm.channel import CHANNELS

    with pytest.raises(ValueError, match=f"a {kind} tag is"):
        CHANNELS[kind].fields_from_tag(rest)
    assert CHANNELS["bsc"].fields_from_tag("4") == {"bits": 4}
    assert CHANNELS["rayleigh"].fields_from_tag("block-nocsi") == {"fading": "block", "csi": False}


def _record_plots(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    drawn: list[dict[str, Any]] = []
    plot = curves._plot

    def record(points: Any, xkey: str, xlabel: str, title: str, bounds: Any, path: Path, **kw: Any) -> None:
        drawn.append(dict(xkey=xkey, xlabel=xlabel, title=title, bounds=bounds, path=path, points=points))
        plot(points, xkey, xlabel, title, bounds, path, **kw)

    monkeypatch.setattr(curves, "_plot", record)
    return drawn


def test_rayleigh_figures_are_named_by_the_channel_against_the_average_snr(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "fig1.csv").write_text("AWGN's\n")  # an AWGN figure in the same folder stays as it is
    drawn = _record_plots(monkeypatch)
    paths = make_curves(tmp_path, ["hc-2phase", "hc-search"], episodes=256, base=FAST, **GRID)
    stem = "rayleigh-fast-csi"
    assert {k: v.name for k, v in paths.items()} == {
        "fig1_csv": f"fig1_{stem}.csv",
        "fig2_csv": f"fig2_{stem}.csv",
        "fig1_png": f"fig1_{stem}.png",
        "fig2_png": f"fig2_{stem}.png",
    }
    assert (tmp_path / "fig1.csv").read_text() == "AWGN's\n" and not (tmp_path / "fig2.csv").exists()
    for key in ("fig1_png", "fig2_png"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = _rows(paths["fig1_csv"])
    assert list(rows[0]) == [*CURVES_CSV_FIELDS, *CHANNEL_FIELDS]
    assert {(r["channel"], r["fading"], r["csi"], r["bits"], r["pb"]) for r in rows} == {
        ("rayleigh", "fast", "True", "8", "0.1")  # bits and pb: their defaults, not used
    }
    assert sorted((r["policy"], float(r["snr_db"])) for r in rows) == sorted(
        (p, s) for p in ("hc-2phase", "hc-search") for s in SNRS
    )
    fig1, fig2 = drawn
    assert fig1["xkey"] == "snr_db" and "average SNR" in fig1["xlabel"]
    assert fig1["bounds"] == {} and fig2["bounds"] == {}  # the AWGN converses are not drawn here
    assert "rayleigh (fast, CSI)" in fig1["title"] and "no converse" in fig1["title"]
    assert "average SNR = 0 dB" in fig2["title"]


def test_awgn_keeps_its_converses_and_titles(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    drawn = _record_plots(monkeypatch)
    make_curves(tmp_path, ["hc-2phase"], episodes=64, base=SMALL, **GRID)
    assert [d["xlabel"] for d in drawn] == ["SNR (dB)", "steps_max"]
    assert all(len(d["bounds"]) == 2 for d in drawn)
    assert drawn[0]["title"] == "Fig. 1: P(fail), steps_max = 10, 64 episodes"
    assert drawn[1]["title"] == "Fig. 2: P(fail), SNR = 0 dB, 64 episodes"


#: ``make_curves`` on AWGN as it was before channels reached the figures (the columns, each row's
#: failures and mean steps, and the saved points' file names, which hash their keys): recorded with the
#: code of then, from ``make_curves(out, ["hc-2phase", "hc-mmse:info=decentralized"], episodes=256,
#: base=SMALL, **GRID)``.
AWGN_BEFORE = {
    "fig1.csv": [
        ("hc-2phase", -2.0, 10, 143, 8.91015625),
        ("hc-2phase", 0.0, 10, 79, 8.0625),
        ("hc-mmse:info=decentralized", -2.0, 10, 197, 9.40625),
        ("hc-mmse:info=decentralized", 0.0, 10, 172, 9.2734375),
    ],
    "fig2.csv": [
        ("hc-2phase", 0.0, 10, 79, 8.0625),
        ("hc-2phase", 0.0, 12, 41, 8.6015625),
        ("hc-mmse:info=decentralized", 0.0, 10, 172, 9.2734375),
        ("hc-mmse:info=decentralized", 0.0, 12, 123, 10.5234375),
    ],
}
AWGN_POINT_FILES = [
    "1d12a3525ebf63cf5ddb8313.json",
    "506dda2a6296dc9211cf6edb.json",
    "5f96b75592b149f4b2009d51.json",
    "725892f3a159f84435b90254.json",
    "911c8da35425b3955734ab2b.json",
    "9e9675da9d321ad9a444c802.json",
]


def test_an_awgn_run_writes_what_it_wrote_before_channels(tmp_path: Path) -> None:
    make_curves(tmp_path, ["hc-2phase", "hc-mmse:info=decentralized"], episodes=256, base=SMALL, **GRID)
    assert sorted(p.name for p in (tmp_path / POINTS_DIR).iterdir()) == AWGN_POINT_FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fig1.csv",
        "fig1.png",
        "fig2.csv",
        "fig2.png",
        "points",
    ]
    for name, want in AWGN_BEFORE.items():
        rows = _rows(tmp_path / name)
        assert list(rows[0]) == list(CURVES_CSV_FIELDS)
        got = [
            (r["policy"], float(r["snr_db"]), int(r["steps_max"]), int(r["failures"]), float(r["mean_steps"]))
            for r in rows
        ]
        assert got == want and {r["episodes"] for r in rows} == {"256"}


def test_a_channel_run_resumes_from_its_points_and_never_reuses_another_channels(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[dict[str, Any]] = []
    evaluate = curves.failure_probability

    def counted(spec: str, config: GuideScoutConfig, *args: Any, **kw: Any) -> Any:
        calls.append(config.to_dict())
        return evaluate(spec, config, *args, **kw)

    monkeypatch.setattr(curves, "failure_probability", counted)
    first = make_curves(tmp_path, ["hc-2phase"], episodes=256, base=FAST, **GRID)
    n_points = len({json.dumps(c, sort_keys=True) for c in calls})
    assert len(calls) == n_points == 3  # -2, 0 dB at 10 steps; 0 dB at 12 steps (0 dB, 10 steps shared)
    texts = {k: first[k].read_text() for k in ("fig1_csv", "fig2_csv")}
    calls.clear()
    again = make_curves(tmp_path, ["hc-2phase"], episodes=256, base=FAST, **GRID)
    assert calls == [] and {k: again[k].read_text() for k in texts} == texts  # every point reused

    block = make_curves(tmp_path, ["hc-2phase"], episodes=256, base=FAST.replace(fading="block"), **GRID)
    assert len(calls) == 3 and {c["fading"] for c in calls} == {"block"}
    assert block["fig1_csv"].name == "fig1_rayleigh-block-csi.csv"
    calls.clear()
    make_curves(tmp_path, ["hc-2phase"], episodes=256, base=SMALL, **GRID)
    assert len(calls) == 3 and all("channel" not in c for c in calls)  # AWGN's keys, evaluated anew
    assert len(list((tmp_path / POINTS_DIR).iterdir())) == 9


def test_the_awgn_reference_is_drawn_beside_the_fading_curve(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    drawn = _record_plots(monkeypatch)
    paths = make_curves(tmp_path, ["hc-2phase"], episodes=256, base=FAST, awgn_reference=True, **GRID)
    rows = _rows(paths["fig1_csv"])
    assert sorted((r["channel"], float(r["snr_db"])) for r in rows) == sorted(
        (c, s) for c in ("awgn", "rayleigh") for s in SNRS
    )
    awgn = {float(r["snr_db"]): int(r["failures"]) for r in rows if r["channel"] == "awgn"}
    alone = make_curves(tmp_path / "awgn", ["hc-2phase"], episodes=256, base=SMALL, **GRID)
    assert awgn == {float(r["snr_db"]): int(r["failures"]) for r in _rows(alone["fig1_csv"])}
    assert {r["channel"] for r in _rows(paths["fig2_csv"])} == {"rayleigh"}  # Fig. 2: the channel's only
    assert len(drawn[0]["points"]) == 4


def test_the_binary_channels_are_drawn_against_pb(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, toy_bits: None
) -> None:
    drawn = _record_plots(monkeypatch)
    grid = {**GRID, "snrs": [0.0], "steps_list": [20], "fig1_steps": 20}
    for name in ("bsc", "bec"):
        base = GuideScoutConfig(height=16, width=16, k=2.0, channel=name, bits=4)
        paths = make_curves(
            tmp_path, ["toy-bits"], episodes=256, base=base, pbs=[0.0, 0.3], fig2_pb=0.3, **grid
        )
        assert paths["fig1_png"].name == f"fig1_{name}-4.png"
        rows = _rows(paths["fig1_csv"])
        assert list(rows[0]) == [*CURVES_CSV_FIELDS, *CHANNEL_FIELDS]
        by_pb = {float(r["pb"]): int(r["failures"]) for r in rows}
        assert by_pb[0.0] == 0 and by_pb[0.3] > 0  # a noiseless channel: every episode arrives
        assert {r["channel"] for r in rows} == {name} and {r["bits"] for r in rows} == {"4"}
        (fig2,) = _rows(paths["fig2_csv"])
        assert float(fig2["pb"]) == 0.3 and int(fig2["failures"]) == by_pb[0.3]  # one evaluation, two rows
    assert [d["xkey"] for d in drawn] == ["pb", "steps_max", "pb", "steps_max"]
    assert drawn[0]["xlabel"] == "crossover probability pb" and drawn[2]["xlabel"] == "erasure probability pb"
    assert "pb = 0.3" in drawn[1]["title"] and all(d["bounds"] == {} for d in drawn)


def _exit_code(argv: list[str]) -> int:
    """``main``'s exit status; argparse's own errors leave by ``SystemExit``."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _argv(out: Path, *extra: str) -> list[str]:
    return ["curves", "--out", str(out), "--episodes", "64", "--steps", "45", "--no-progress", *extra]


@pytest.mark.parametrize(
    "extra, words",
    [
        (("--channel", "bsc", "--snr-min", "0"), "--snr-min: the bsc channel sends bits, it has no SNR"),
        (("--channel", "bec", "--snr-step", "2", "--snr-max", "3"), "--snr-max, --snr-step: the bec channel"),
        (("--channel", "rayleigh", "--pb-values", "0.1"), "--pb-values is for --channel bsc or bec"),
        (
            (
                "--fig2-pb",
                "0.1",
            ),
            "--fig2-pb is for --channel bsc or bec",  # the registry's channels that send bits
        ),
        (("--channel", "bsc", "--pb-values", "0.1", "0.1"), "names a value twice"),
        (("--channel", "bsc", "--pb-values", "1.5"), "must be within [0, 1]"),
        (("--channel", "bsc", "--bits", "0"), "bits must be an integer within [1, 64]"),
        (("--channel", "awgn", "--fading", "block"), "fading is a parameter of another channel"),
        (("--no-csi",), "csi is a parameter of another channel"),
        (("--channel", "bsc", "--awgn-reference"), "--awgn-reference is for --channel rayleigh"),
        (("--channel", "rayleigh", "--no-csi"), "no policy runs on the rayleigh (fast, no CSI) channel"),
        (("--channel", "bsc"), "no policy runs on the bsc (8 bits) channel"),
        (("--channel", "rayleigh", "--policies", "hc-2phase", "nope"), "unknown policy 'nope'"),
        (
            (
                "--channel",
                "qam",
            ),
            "invalid choice",
        ),
    ],
)
def test_bad_channel_flags_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: tuple[str, ...], words: str
) -> None:
    assert _exit_code(_argv(tmp_path / "out", *extra)) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "out").exists()


def test_zoo_on_a_channel_without_rows_of_it_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--zoo`` draws the index's rows of the figures' channel; an index with none is refused."""
    (tmp_path / "m.zip").write_bytes(b"")
    index = tmp_path / "index.csv"
    index.write_text(
        "path,algo,snr_db,steps_max,context,seed,kind,recipe,channel,pb\n"
        f"{tmp_path / 'm.zip'},rmaddpg,0,45,true,0,final,default,awgn,\n",
        encoding="utf-8",
    )
    assert _exit_code(_argv(tmp_path / "out", "--channel", "rayleigh", "--zoo", str(index))) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "has no row of channel rayleigh-fast-csi (it has: awgn)" in err, err
    assert not (tmp_path / "out").exists()


def test_a_channel_with_zoo_models_alone_is_drawn(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On the Z channel no heuristic runs (HC (Bits) refuses it, with a notice), and the figure is the
    zoo's model of the channel alone."""
    model = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScout-v0_25" / "final_model.zip"
    index = tmp_path / "index.csv"
    index.write_text(
        "path,algo,snr_db,steps_max,context,seed,kind,recipe,channel,pb\n"
        f"{model},rmaddpg,,45,true,0,selected,guarded-best,zc-4,0.1\n",
        encoding="utf-8",
    )
    argv = _argv(tmp_path / "out", "--channel", "zc", "--bits", "4", "--policies", "hc-bits")
    argv += ["--pb-values", "0.1", "--fig2-pb", "0.1", "--zoo", str(index), "--zoo-recipe", "guarded-best"]
    assert _exit_code(argv) == 0
    assert "skipped hc-bits:" in capsys.readouterr().out
    rows = _rows(tmp_path / "out" / "fig1_zc-4.csv")
    assert [(r["policy"], r["recipe"], r["pb"], r["episodes"]) for r in rows] == [
        ("rmaddpg", "guarded-best", "0.1", "64")
    ]


def test_a_refused_scheme_is_skipped_with_a_notice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = _argv(tmp_path, "--channel", "rayleigh", "--snr-min", "0", "--snr-max", "0", "--policies")
    assert main([*argv, "hc-2phase", "hc-search:info=shared"]) == 0
    out = capsys.readouterr().out
    assert "Fig. 1 on rayleigh (fast, CSI): P_fail, 64 episodes a point (seed 0)" in out
    (notice,) = [line for line in out.splitlines() if line.startswith("skipped")]
    assert notice.startswith(
        "skipped hc-search:info=shared: hc-search:info=shared runs on the AWGN channel only"
    )
    rows = _rows(tmp_path / "fig1_rayleigh-fast-csi.csv")
    assert {r["policy"] for r in rows} == {"hc-2phase"} and not (tmp_path / "fig1.csv").exists()
    assert main([*argv, "hc-2phase", "hc-search:info=shared", "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines[0] == {"skipped": "hc-search:info=shared", "why": notice.split(": ", 1)[1]}
    assert set(lines[-1]) == {"fig1_csv", "fig2_csv", "fig1_png", "fig2_png"}


def test_the_binary_command_line_reads_pb_values(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], toy_bits: None
) -> None:
    argv = ["curves", "--out", str(tmp_path), "--episodes", "64", "--steps", "45", "--no-progress"]
    argv += ["--channel", "bec", "--bits", "4", "--policies", "toy-bits", "hc-mmse"]
    assert main([*argv, "--pb-values", "0", "0.2", "--fig2-pb", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "Fig. 1 on bec (4 bits)" in out and "pb 0" in out and "pb 0.2" in out
    assert "skipped hc-mmse: hc-mmse sends complex symbols" in out
    rows = _rows(tmp_path / "fig1_bec-4.csv")
    assert [float(r["pb"]) for r in rows] == [0.0, 0.2] and {r["snr_db"] for r in rows} == {"0.0"}
    assert [float(r["pb"]) for r in _rows(tmp_path / "fig2_bec-4.csv")] == [0.2]


# -- the committed figures off AWGN (docs/figures/fig{1,2}_<channel>.csv, `make curves-channels`) ---------

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"


def _make_words(variable: str, flag: str) -> list[str]:
    """The words after ``flag`` in the Makefile's ``variable`` (what ``make curves-channels`` passes)."""
    line = next(s for s in (ROOT / "Makefile").read_text().splitlines() if s.startswith(f"{variable} :="))
    words = line.split()
    start = words.index(flag) + 1
    end = next((j for j in range(start, len(words)) if words[j].startswith("--")), len(words))
    return words[start:end]


def _check_rule(rows: list[dict[str, str]]) -> None:
    target = int(_make_words("CHANNEL_RULE", "--target-failures")[0])
    cap = int(_make_words("CHANNEL_RULE", "--max-episodes")[0])
    for r in rows:
        episodes, failures = int(r["episodes"]), int(r["failures"])
        assert r["eval_seed"] == "0" and failures <= episodes <= cap, r
        assert failures >= target or episodes == cap, r
        assert (r["target_failures"], r["max_episodes"]) == (str(target), str(cap)), r


@pytest.mark.parametrize("fading", ["fast", "block"])
def test_the_committed_rayleigh_figures_hold_every_scheme_at_every_point(fading: str) -> None:
    specs = _make_words("RAYLEIGH_CURVES_ARGS", "--policies")
    lo, hi, step = (
        float(_make_words("RAYLEIGH_CURVES_ARGS", f"--snr-{w}")[0]) for w in ("min", "max", "step")
    )
    snrs = sorted(float(x) for x in np.round(np.arange(lo, hi + 1e-9, step), 6))
    fig1 = _rows(FIGURES / f"fig1_rayleigh-{fading}-csi.csv")
    fig2 = _rows(FIGURES / f"fig2_rayleigh-{fading}-csi.csv")
    for rows in (fig1, fig2):
        assert list(rows[0]) == [*CURVES_CSV_FIELDS, *CHANNEL_FIELDS]
        _check_rule(rows)
        for r in rows:
            if r["recipe"]:  # a learned row (the zoo's models of this channel): no info
                assert r["info"] == "" and r["channel"] == "rayleigh"
                continue
            assert r["info"] == (
                "decentralized" if "decentralized" in r["policy"] or r["policy"] == "hc-search" else "shared"
            )
    for spec in specs:
        for channel in ("rayleigh", "awgn"):  # the figure's channel and the AWGN reference
            mine = [r for r in fig1 if r["policy"] == spec and r["channel"] == channel]
            assert sorted(float(r["snr_db"]) for r in mine) == snrs, (spec, channel)
            assert {r["steps_max"] for r in mine} == {"45"}
            if channel == "rayleigh":
                assert {(r["fading"], r["csi"]) for r in mine} == {(fading, "True")}
        steps = sorted(int(r["steps_max"]) for r in fig2 if r["policy"] == spec)
        assert steps == [40, 45, 50, 55] and {r["snr_db"] for r in fig2} == {"0.0"}
    assert {r["channel"] for r in fig2} == {"rayleigh"}
    assert (FIGURES / f"fig1_rayleigh-{fading}-csi.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_committed_awgn_references_are_the_same_episodes_as_the_awgn_figure() -> None:
    """Both fadings' AWGN rows are one evaluation each, and the first episodes of seed 0 that Fig. 1 on
    AWGN (docs/figures/fig1.csv, 1000 failures a point) plays: a shorter run has no more failures, an equal
    one the same, a longer one no fewer (the heuristics' counts are exact)."""
    fast, block = (
        sorted(
            (r["policy"], r["snr_db"], r["episodes"], r["failures"])
            for r in _rows(FIGURES / f"fig1_rayleigh-{f}-csi.csv")
            if r["channel"] == "awgn"
        )
        for f in ("fast", "block")
    )
    assert fast == block and fast
    awgn = {(r["policy"], float(r["snr_db"])): r for r in _rows(FIGURES / "fig1.csv") if not r["recipe"]}
    compared = 0
    for policy, snr, episodes, failures in fast:
        old = awgn.get((policy, float(snr)))
        if old is None:
            continue
        n, k, big_n, big_k = int(episodes), int(failures), int(old["episodes"]), int(old["failures"])
        compared += 1
        assert (k <= big_k) if n < big_n else (k == big_k) if n == big_n else (k >= big_k), (policy, snr)
    assert compared >= 20  # -4 ... 4 dB of every scheme


@pytest.mark.parametrize("channel", ["bsc", "bec"])
def test_the_committed_binary_figures_are_against_pb(channel: str) -> None:
    fig1 = FIGURES / f"fig1_{channel}-8.csv"
    if not fig1.exists():
        pytest.skip(f"no {fig1.name}")
    variable = f"{channel.upper()}_CURVES_ARGS"
    assert _make_words(variable, "--channel") == [channel] and _make_words(variable, "--bits") == ["8"]
    pbs = [float(x) for x in _make_words(variable, "--pb-values")]
    fig2_pb = float(_make_words(variable, "--fig2-pb")[0])
    rows = _rows(fig1)
    assert list(rows[0]) == [*CURVES_CSV_FIELDS, *CHANNEL_FIELDS]
    _check_rule(rows)
    assert sorted(float(r["pb"]) for r in rows) == sorted(pbs)
    assert {(r["policy"], r["channel"], r["bits"], r["steps_max"]) for r in rows} == {
        ("hc-bits", channel, "8", "45")
    }
    fig2 = _rows(FIGURES / f"fig2_{channel}-8.csv")
    _check_rule(fig2)
    assert sorted(int(r["steps_max"]) for r in fig2) == [40, 45, 50, 55]
    assert {float(r["pb"]) for r in fig2} == {fig2_pb}


@pytest.mark.parametrize(
    ("variable", "tag", "heuristic"),
    [("BSC4", "bsc-4", True), ("ZC4", "zc-4", False), ("BEC4", "bec-4", True)],
)
def test_the_committed_4_bit_figures_hold_every_listed_learned_point(
    variable: str, tag: str, heuristic: bool
) -> None:
    """Fig. 1 on a binary channel with 4 bits (``<CHANNEL>4_CURVES_ARGS``): HC (Bits) at every pb of the grid
    where it runs (not on the Z channel), and every zoo row of that channel and recipe (each seed at each pb
    it is listed at), under the channels' rule."""
    from effcomm.curves import read_zoo_index

    variable = f"{variable}_CURVES_ARGS"
    channel = tag.split("-")[0]
    assert _make_words(variable, "--channel") == [channel] and _make_words(variable, "--bits") == ["4"]
    recipe = _make_words(variable, "--zoo-recipe")
    pbs = sorted(float(x) for x in _make_words(variable, "--pb-values"))
    rows = _rows(FIGURES / f"fig1_{tag}.csv")
    _check_rule(rows)
    hc = sorted(float(r["pb"]) for r in rows if r["policy"] == "hc-bits")
    assert hc == (pbs if heuristic else [])
    learned = sorted((r["spec"], float(r["pb"])) for r in rows if r["recipe"])
    listed = sorted(
        (z.listed, float(z.pb))
        for z in read_zoo_index(ROOT / "runs" / "zoo" / "index.csv", recipes=recipe, channels=[tag])
        if z.pb is not None and float(z.pb) in pbs
    )
    assert learned == listed and len({spec for spec, _ in learned}) == 3
    assert {(r["channel"], r["bits"], r["steps_max"]) for r in rows} == {(channel, "4", "45")}
    fig2 = _rows(FIGURES / f"fig2_{tag}.csv")
    _check_rule(fig2)
    assert {float(r["pb"]) for r in fig2} == {float(_make_words(variable, "--fig2-pb")[0])}


def test_the_committed_block_fading_figure_without_csi_holds_every_listed_learned_point() -> None:
    """Fig. 1 on block fading without CSI (``NOCSI_CURVES_ARGS``): both pilot receivers at every SNR of the
    grid, and every zoo row of that channel (the default recipe: each seed at each SNR it is listed at)."""
    from effcomm.curves import read_zoo_index

    specs = _make_words("NOCSI_CURVES_ARGS", "--policies")
    lo, hi, step = (float(_make_words("NOCSI_CURVES_ARGS", f"--snr-{w}")[0]) for w in ("min", "max", "step"))
    snrs = sorted(float(x) for x in np.round(np.arange(lo, hi + 1e-9, step), 6))
    rows = _rows(FIGURES / "fig1_rayleigh-block-nocsi.csv")
    _check_rule(rows)
    for spec in specs:
        assert sorted(float(r["snr_db"]) for r in rows if r["policy"] == spec) == snrs, spec
    learned = sorted((r["spec"], float(r["snr_db"])) for r in rows if r["recipe"])
    listed = sorted(
        (z.listed, float(z.snr_db))
        for z in read_zoo_index(
            ROOT / "runs" / "zoo" / "index.csv", recipes=["default"], channels=["rayleigh-block-nocsi"]
        )
        if z.snr_db is not None and float(z.snr_db) in snrs
    )
    assert learned == listed and len({spec for spec, _ in learned}) == 3
    assert {(r["channel"], r["fading"], r["csi"]) for r in rows} == {("rayleigh", "block", "False")}
