"""``effcomm curves --zoo``: learned rows of a zoo index on Figs. 1–2.

No learned checkpoint is small enough to commit, so the "checkpoints" here are ``*.toy`` files read by a
loader this module registers (:func:`effcomm.policies.register_loader`, the registry any learner plugs
into): a file holds the heuristic spec it plays. The world is 32×32 with k = 4 and a few hundred episodes,
so every evaluation takes milliseconds.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

from effcomm import policies
from effcomm.cli import main
from effcomm.curves import CURVES_CSV_FIELDS, make_curves, read_zoo_index
from effcomm.envs.config import GuideScoutConfig
from effcomm.evaluation import failure_probability
from effcomm.policies import BatchedPolicy, make_policy, register_loader

BASE = GuideScoutConfig(height=32, width=32, k=4.0)
EPISODES = 300
SEED = 3
SNRS = (-6.0, -3.0, 0.0)
FIG1_STEPS = 10
STEPS = (10, 12)
HEADER = "path,algo,snr_db,steps_max,context,seed,kind,recipe"


#: The ``.toy`` files loaded, in order (cleared by :func:`toy_loader`).
LOADS: list[str] = []


def _load_toy(spec: str) -> BatchedPolicy:
    """A ``.toy`` file's policy: the heuristic spec it holds."""
    LOADS.append(Path(spec).name)
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"toy checkpoint {spec!r} not found")
    return make_policy(path.read_text(encoding="utf-8").strip())


@pytest.fixture
def toy_loader(monkeypatch: pytest.MonkeyPatch) -> None:
    """Registers the ``*.toy`` loader for one test (the registries are restored afterwards)."""
    policies.loader_names()  # read the entry points first, so the copy below holds them
    monkeypatch.setattr(policies, "_LOADERS", dict(policies._LOADERS))
    register_loader("toy", lambda spec: spec.endswith(".toy"), _load_toy, "toy *.toy")
    LOADS.clear()


def _write_models(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "a.toy").write_text("hc-2phase\n", encoding="utf-8")
    (folder / "b.toy").write_text("hc-mmse\n", encoding="utf-8")
    (folder / "c.toy").write_text("hc-2phase:power=clip\n", encoding="utf-8")
    for name in ("off.toy", "paper.toy", "ppo.toy"):
        (folder / name).write_text("hc-mmse\n", encoding="utf-8")


def _index(tmp_path: Path) -> Path:
    """A zoo index in ``tmp_path/runs/zoo`` whose paths are relative to ``tmp_path`` (as the project's
    are relative to its root)."""
    _write_models(tmp_path / "models")
    rows = [
        "models/a.toy,rmaddpg,-3,10,true,0,final,default",  # Fig. 1
        "models/b.toy,rmaddpg,-3,10,true,1,final,default",  # Fig. 1, a second seed at the same point
        "models/a.toy,rmaddpg,0,10,true,0,final,default",  # Fig. 1 and Fig. 2 (0 dB, 10 steps)
        "models/c.toy,rmaddpg,0,12,false,2,final,default",  # Fig. 2 only, no context
        "models/off.toy,rmaddpg,-4,10,true,0,final,default",  # -4 dB: not on Fig. 1's grid
        "models/off.toy,rmaddpg,0,11,true,0,final,default",  # 11 steps: on neither figure
        "models/paper.toy,rmaddpg,-3,10,true,5,selected,paper",  # another recipe
        "models/ppo.toy,recurrentppo,0,10,true,0,final,default",  # another learner
    ]
    index = tmp_path / "runs" / "zoo" / "index.csv"
    index.parent.mkdir(parents=True)
    index.write_text("\n".join([HEADER, *rows]) + "\n", encoding="utf-8")
    return index


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _curves(tmp_path: Path, index: Path, **kwargs: object) -> Path:
    out = tmp_path / "out"
    make_curves(
        out,
        policies=["hc-mmse", "hc-2phase"],
        episodes=EPISODES,
        seed=SEED,
        snrs=SNRS,
        steps_list=STEPS,
        fig1_steps=FIG1_STEPS,
        fig2_snr=0.0,
        base=BASE,
        zoo=index,
        **kwargs,  # type: ignore[arg-type]
    )
    return out


@pytest.mark.usefixtures("toy_loader")
def test_learned_rows_are_evaluated_at_the_points_they_name(tmp_path: Path) -> None:
    index = _index(tmp_path)
    out = _curves(tmp_path, index)
    assert set(LOADS) == {"a.toy", "b.toy", "c.toy"}  # the rows off the figures or of another recipe: never
    models = tmp_path / "models"
    fig1, fig2 = _rows(out / "fig1.csv"), _rows(out / "fig2.csv")
    assert list(fig1[0]) == list(CURVES_CSV_FIELDS)
    heur1 = [(r["policy"], r["spec"], r["seed"], float(r["snr_db"])) for r in fig1 if r["recipe"] == ""]
    assert heur1 == [(p, p, "", s) for p in ("hc-mmse", "hc-2phase") for s in SNRS]
    learned1 = [
        (r["policy"], Path(r["spec"]).name, r["seed"], float(r["snr_db"]), int(r["steps_max"]), r["context"])
        for r in fig1
        if r["recipe"]
    ]
    assert learned1 == [
        ("rmaddpg", "a.toy", "0", -3.0, 10, "True"),
        ("rmaddpg", "b.toy", "1", -3.0, 10, "True"),
        ("rmaddpg", "a.toy", "0", 0.0, 10, "True"),
    ]
    learned2 = [
        (r["policy"], Path(r["spec"]).name, r["seed"], float(r["snr_db"]), int(r["steps_max"]), r["context"])
        for r in fig2
        if r["recipe"]
    ]
    assert learned2 == [
        ("rmaddpg", "a.toy", "0", 0.0, 10, "True"),
        ("rmaddpg-nocontext", "c.toy", "2", 0.0, 12, "False"),
    ]
    assert {r["recipe"] for r in fig1 + fig2 if r["recipe"]} == {"default"}
    assert all(r["eval_seed"] == str(SEED) and r["episodes"] == str(EPISODES) for r in fig1 + fig2)
    # the rows are the evaluator's: same spec, config (the row's context), episodes and seed
    for row in [r for r in fig1 + fig2 if r["recipe"]]:
        cfg = BASE.replace(
            snr_db=float(row["snr_db"]), steps_max=int(row["steps_max"]), context=row["context"] == "True"
        )
        assert Path(row["spec"]).parent == models
        ref = failure_probability(row["spec"], cfg, EPISODES, SEED)
        assert int(row["failures"]) == ref.failures and float(row["p_fail"]) == ref.p_fail
        assert float(row["mean_steps"]) == ref.mean_steps
    for name in ("fig1.png", "fig2.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.usefixtures("toy_loader")
def test_other_recipes_are_chosen_by_name(tmp_path: Path) -> None:
    index = _index(tmp_path)
    out = _curves(tmp_path, index, zoo_recipes=["paper"])
    learned = [
        (r["policy"], r["seed"], r["recipe"], r["snr_db"]) for r in _rows(out / "fig1.csv") if r["recipe"]
    ]
    assert learned == [("rmaddpg", "5", "paper", "-3.0")]
    assert set(LOADS) == {"paper.toy"}
    assert not [r for r in _rows(out / "fig2.csv") if r["recipe"]]
    assert len(read_zoo_index(index, None, None)) == 8


@pytest.mark.usefixtures("toy_loader")
def test_other_learners_are_chosen_by_name(tmp_path: Path) -> None:
    index = _index(tmp_path)
    assert {r.algo for r in read_zoo_index(index)} == {"rmaddpg"}  # the figures' learner by default
    both = read_zoo_index(index, algos=["rmaddpg", "recurrentppo"])
    assert sorted(Path(r.path).name for r in both if r.algo == "recurrentppo") == ["ppo.toy"]
    out = _curves(tmp_path, index, zoo_algos=["recurrentppo"])
    learned = [(r["policy"], r["snr_db"], r["steps_max"]) for r in _rows(out / "fig1.csv") if r["recipe"]]
    assert learned == [("recurrentppo", "0.0", "10")]
    with pytest.raises(ValueError, match="no row of algo td3"):
        read_zoo_index(index, algos=["td3"])


@pytest.mark.usefixtures("toy_loader")
def test_paths_resolve_from_the_current_directory_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    index = _index(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    _write_models(elsewhere / "models")
    monkeypatch.chdir(elsewhere)
    assert {r.path for r in read_zoo_index(index)} == {f"models/{n}.toy" for n in ("a", "b", "c", "off")}
    monkeypatch.chdir(tmp_path / "runs")
    assert {Path(r.path).parent for r in read_zoo_index(index)} == {tmp_path / "models"}


def _cli(tmp_path: Path, index: Path, *extra: str) -> list[str]:
    return [
        "curves",
        "--out",
        str(tmp_path / "out"),
        "--policies",
        "hc-2phase",
        "--zoo",
        str(index),
        "--episodes",
        "64",
        "--snr-min",
        "-3",
        "--snr-max",
        "0",
        "--snr-step",
        "3",
        "--steps",
        "10",
        "--workers",
        "1",
        "--no-progress",
        *extra,
    ]


@pytest.mark.usefixtures("toy_loader")
def test_cli_draws_the_zoo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The CLI's world and Fig. 1 length are the paper's (45 steps); 64 episodes a point."""
    _write_models(tmp_path / "models")
    index = tmp_path / "index.csv"
    rows = [
        "models/a.toy,rmaddpg,-3,45,true,0,final,default",
        "models/b.toy,rmaddpg,-3,45,true,1,final,default",
        "models/a.toy,rmaddpg,0,45,true,0,final,default",  # on both figures
        "models/c.toy,rmaddpg,-2,45,true,2,final,default",  # off the grid
    ]
    index.write_text("\n".join([HEADER, *rows]) + "\n", encoding="utf-8")
    assert main(_cli(tmp_path, index, "--steps", "45", "--json")) == 0
    fig1, fig2 = _rows(tmp_path / "out" / "fig1.csv"), _rows(tmp_path / "out" / "fig2.csv")
    assert [(r["policy"], r["seed"], r["snr_db"]) for r in fig1 if r["recipe"]] == [
        ("rmaddpg", "0", "-3.0"),
        ("rmaddpg", "1", "-3.0"),
        ("rmaddpg", "0", "0.0"),
    ]
    assert [(r["policy"], r["seed"], r["steps_max"]) for r in fig2 if r["recipe"]] == [("rmaddpg", "0", "45")]
    assert fig2[-1]["failures"] == fig1[-1]["failures"]
    log = capsys.readouterr().out.splitlines()  # --json: one line per evaluation
    assert sum('"policy": "rmaddpg"' in line for line in log) == 3  # the shared point is evaluated once
    assert sum('"policy": "hc-2phase"' in line for line in log) == 2


def _bad_indexes(tmp_path: Path) -> list[tuple[Path, str]]:
    _write_models(tmp_path / "models")
    missing_row = tmp_path / "missing_row.csv"
    missing_row.write_text(f"{HEADER}\nmodels/nope.toy,rmaddpg,0,10,true,0,final,default\n", encoding="utf-8")
    columns = tmp_path / "columns.csv"
    columns.write_text("model,snr\nmodels/a.toy,0\n", encoding="utf-8")
    bad_value = tmp_path / "bad_value.csv"
    bad_value.write_text(f"{HEADER}\nmodels/a.toy,rmaddpg,0,10,maybe,0,final,default\n", encoding="utf-8")
    recipe = tmp_path / "recipe.csv"
    recipe.write_text(f"{HEADER}\nmodels/a.toy,rmaddpg,0,10,true,0,final,paper\n", encoding="utf-8")
    return [
        (tmp_path / "no_such_index.csv", "not found"),
        (missing_row, "nope.toy"),
        (columns, "lack path"),
        (bad_value, "maybe"),
        (recipe, "no row of recipe default"),
    ]


@pytest.mark.usefixtures("toy_loader")
def test_bad_index_is_one_line_exit_2_and_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for index, words in _bad_indexes(tmp_path):
        with pytest.raises(SystemExit) as exc:
            sys.exit(main(_cli(tmp_path, index)))
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("effcomm: error: ") and err.count("\n") == 1, err
        assert words in err and "Traceback" not in err, err
        assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("flag", ["--zoo-recipe", "--zoo-algo"])
def test_a_recipe_or_learner_without_an_index_is_refused(
    flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["curves", "--out", str(tmp_path / "out"), flag, "paper", "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"effcomm: error: {flag} needs --zoo INDEX.csv\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.usefixtures("toy_loader")
def test_a_second_run_reuses_the_saved_points_and_redoes_what_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Resumable figures: every finished evaluation is saved in OUT/points/; a rerun with the same
    spec, checkpoint content, game, episodes and seed reuses it, and writes the same rows."""
    import effcomm.curves as curves

    index = _index(tmp_path)
    out = _curves(tmp_path, index)
    first = {name: (out / name).read_text() for name in ("fig1.csv", "fig2.csv")}
    saved = sorted((out / curves.POINTS_DIR).glob("*.json"))
    assert len(saved) == 2 * (len(SNRS) + len(STEPS)) - 2 + 4  # heuristics (0 dB / 10 shared) + 4 learned
    calls: list[str] = []

    def counting(spec: str, *args: object, **kwargs: object) -> object:
        calls.append(Path(spec).name)
        return failure_probability(spec, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(curves, "failure_probability", counting)
    assert _curves(tmp_path, index) == out and not calls  # nothing evaluated again
    assert {name: (out / name).read_text() for name in first} == first
    (tmp_path / "models" / "b.toy").write_text("hc-2phase\n", encoding="utf-8")  # retrained in place
    damaged = next(p for p in saved if "b.toy" not in json.loads(p.read_text())["key"]["spec"])
    damaged.write_text("{not json")  # a damaged file is evaluated again, not trusted
    _curves(tmp_path, index)
    assert "b.toy" in calls and len(calls) == 2, calls
    calls.clear()
    _curves(tmp_path, index, reuse=False)
    assert len(calls) == len(saved)


# -- the index's channel column ---------------------------------------------------------------------
CHANNEL_HEADER = f"{HEADER},channel,pb"
RAYLEIGH = BASE.replace(channel="rayleigh")
BSC = BASE.replace(channel="bsc", bits=4)


def _channel_index(tmp_path: Path) -> Path:
    """:func:`_index`'s rows with the channel column (all ``awgn``), and rows of two other channels."""
    old = _index(tmp_path)
    models = tmp_path / "models"
    (models / "ray.toy").write_text("hc-2phase\n", encoding="utf-8")  # runs on Rayleigh with CSI
    (models / "bits.toy").write_text("hc-bits\n", encoding="utf-8")
    lines = old.read_text(encoding="utf-8").splitlines()
    rows = [f"{line},awgn," for line in lines[1:]]
    rows += [
        "models/ray.toy,rmaddpg,-3,10,true,0,final,default,rayleigh-fast-csi,",  # Fig. 1 on Rayleigh
        "models/ray.toy,rmaddpg,0,12,true,0,final,default,rayleigh-fast-csi,",  # Fig. 2 on Rayleigh
        "models/nope.toy,rmaddpg,0,10,true,0,final,default,rayleigh-block-nocsi,",  # never read
        "models/bits.toy,rmaddpg,,10,true,0,final,default,bsc-4,0.05",  # Fig. 1 on the 4-bit BSC
        "models/bits.toy,rmaddpg,,12,true,0,final,default,bsc-4,0.1",  # Fig. 2 there (its fig2_pb)
        "models/bits.toy,rmaddpg,,10,true,0,final,default,bsc-8,0.05",  # another BSC: never drawn
    ]
    index = tmp_path / "runs" / "zoo" / "channels.csv"
    index.write_text("\n".join([CHANNEL_HEADER, *rows]) + "\n", encoding="utf-8")
    return index


@pytest.mark.usefixtures("toy_loader")
def test_an_awgn_figure_draws_the_awgn_rows_only_as_an_index_without_the_column(tmp_path: Path) -> None:
    """The same figures from an index without the channel column (all AWGN) and from one that names the
    channel and has rows of other channels too."""
    new = _channel_index(tmp_path)
    old = tmp_path / "runs" / "zoo" / "index.csv"  # written by _index, without the column
    assert "channel" not in old.read_text().splitlines()[0]
    first = _curves(tmp_path, old)

    def same(folder: Path) -> dict[str, list[dict[str, str]]]:  # every column but the time taken
        return {n: [{**r, "seconds": ""} for r in _rows(folder / n)] for n in ("fig1.csv", "fig2.csv")}

    before = same(first)
    LOADS.clear()
    second = tmp_path / "out-channels"
    make_curves(
        second,
        policies=["hc-mmse", "hc-2phase"],
        episodes=EPISODES,
        seed=SEED,
        snrs=SNRS,
        steps_list=STEPS,
        fig1_steps=FIG1_STEPS,
        fig2_snr=0.0,
        base=BASE,
        zoo=new,
    )
    assert same(second) == before
    assert set(LOADS) == {"a.toy", "b.toy", "c.toy"}  # no model of another channel is built
    assert {r.channel for r in read_zoo_index(old)} == {"awgn"}


def _channel_curves(tmp_path: Path, index: Path, base: GuideScoutConfig, **kwargs: object) -> Path:
    out = tmp_path / "out"
    make_curves(
        out,
        policies=["hc-2phase", "hc-bits"],
        episodes=EPISODES,
        seed=SEED,
        snrs=SNRS,
        steps_list=STEPS,
        fig1_steps=FIG1_STEPS,
        fig2_snr=0.0,
        base=base,
        zoo=index,
        pbs=(0.05, 0.2),
        **kwargs,  # type: ignore[arg-type]
    )
    return out


@pytest.mark.usefixtures("toy_loader")
def test_a_rayleigh_figure_draws_the_rows_of_its_channel(tmp_path: Path) -> None:
    index = _channel_index(tmp_path)
    out = _channel_curves(tmp_path, index, RAYLEIGH)
    assert set(LOADS) == {"ray.toy"}
    fig1, fig2 = _rows(out / "fig1_rayleigh-fast-csi.csv"), _rows(out / "fig2_rayleigh-fast-csi.csv")
    learned1 = [(Path(r["spec"]).name, float(r["snr_db"]), int(r["steps_max"])) for r in fig1 if r["recipe"]]
    learned2 = [(Path(r["spec"]).name, float(r["snr_db"]), int(r["steps_max"])) for r in fig2 if r["recipe"]]
    assert learned1 == [("ray.toy", -3.0, 10)] and learned2 == [("ray.toy", 0.0, 12)]
    for row in [r for r in fig1 + fig2 if r["recipe"]]:  # the evaluator's, on the channel
        assert (row["channel"], row["fading"], row["csi"]) == ("rayleigh", "fast", "True")
        cfg = RAYLEIGH.replace(snr_db=float(row["snr_db"]), steps_max=int(row["steps_max"]))
        ref = failure_probability(row["spec"], cfg, EPISODES, SEED)
        assert int(row["failures"]) == ref.failures and float(row["mean_steps"]) == ref.mean_steps


@pytest.mark.usefixtures("toy_loader")
def test_a_binary_figure_draws_the_rows_of_its_channel_at_their_pb(tmp_path: Path) -> None:
    index = _channel_index(tmp_path)
    out = _channel_curves(tmp_path, index, BSC)
    assert set(LOADS) == {"bits.toy"}
    fig1, fig2 = _rows(out / "fig1_bsc-4.csv"), _rows(out / "fig2_bsc-4.csv")
    learned1 = [(Path(r["spec"]).name, float(r["pb"]), int(r["steps_max"])) for r in fig1 if r["recipe"]]
    learned2 = [(Path(r["spec"]).name, float(r["pb"]), int(r["steps_max"])) for r in fig2 if r["recipe"]]
    assert learned1 == [("bits.toy", 0.05, 10)] and learned2 == [("bits.toy", 0.1, 12)]
    for row in [r for r in fig1 + fig2 if r["recipe"]]:
        assert (row["channel"], row["bits"]) == ("bsc", "4")
        cfg = BSC.replace(pb=float(row["pb"]), steps_max=int(row["steps_max"]))
        ref = failure_probability(row["spec"], cfg, EPISODES, SEED)
        assert int(row["failures"]) == ref.failures and float(row["mean_steps"]) == ref.mean_steps


@pytest.mark.usefixtures("toy_loader")
def test_a_figure_of_a_channel_without_rows_is_refused(tmp_path: Path) -> None:
    index = _channel_index(tmp_path)
    with pytest.raises(ValueError, match=r"has no row of channel bec-4 \(it has: awgn, bsc-4, bsc-8, rayl"):
        _channel_curves(tmp_path, index, BASE.replace(channel="bec", bits=4))
    assert not (tmp_path / "out").exists()


def test_a_rows_channel_and_point_are_read_and_checked(tmp_path: Path) -> None:
    _write_models(tmp_path / "models")
    good = tmp_path / "good.csv"
    good.write_text(
        f"{CHANNEL_HEADER}\nmodels/a.toy,rmaddpg,5,45,true,0,final,default,rayleigh-block-nocsi,\n"
        "models/b.toy,rmaddpg,,40,false,1,final,default,bec-16,0.25\n",
        encoding="utf-8",
    )
    fading, binary = read_zoo_index(good, None, None)
    assert (fading.channel, fading.snr_db, fading.pb) == ("rayleigh-block-nocsi", 5.0, None)
    assert fading.config() == GuideScoutConfig(
        channel="rayleigh", fading="block", csi=False, snr_db=5.0, steps_max=45
    )
    assert (binary.channel, binary.snr_db, binary.pb) == ("bec-16", None, 0.25)
    assert binary.config(BASE) == BASE.replace(channel="bec", bits=16, pb=0.25, steps_max=40, context=False)
    assert [r.channel for r in read_zoo_index(good, None, None, channels=["bec-16"])] == ["bec-16"]
    bad = {  # snr_db, …, channel, pb
        "0,rayleigh-fast,": "unknown channel 'rayleigh-fast'",
        ",bsc-08,0.1": "unknown channel 'bsc-08'",
        "0,qam-4,": "unknown channel 'qam-4'",
        "0,,": "empty channel",
        "0,awgn,0.1": "pb must be empty on the awgn channel",
        ",bsc-8,": "empty pb",
        ",bec-8,1.5": "pb must be a probability within [0, 1]",
        "0,bsc-8,0.1": "snr_db must be empty on the bsc channel",
        ",awgn,": "empty snr_db",
    }
    for values, words in bad.items():
        snr, channel = values.split(",", 1)
        index = tmp_path / "bad.csv"
        index.write_text(f"{CHANNEL_HEADER}\nmodels/a.toy,rmaddpg,{snr},45,true,0,final,default,{channel}\n")
        with pytest.raises(ValueError, match=r"bad\.csv' line 2: ") as exc:
            read_zoo_index(index, None, None)
        assert words in str(exc.value) and "\n" not in str(exc.value), (values, exc.value)
