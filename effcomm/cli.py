"""``effcomm`` command line: ``eval``, ``curves``, ``rollout``, ``constellations``, ``train``, ``sweep``.

Bad input gives one line on stderr (``effcomm: error: …``) and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from typing import NoReturn

from effcomm.arguments import add_config_arguments
from effcomm.envs.config import GuideScoutConfig
from effcomm.io import atomic_write_json
from effcomm.policies import RL_EXTRA_HINT
from effcomm.stopping import StoppingRule


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"effcomm: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _count(text: str) -> int:
    """A count >= 1: ``1000000``, ``1_000_000`` or ``1e6``."""
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        try:
            number = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not number.is_integer():
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        value = int(number)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text}")
    return value


def _cap(text: str) -> tuple[str, int]:
    name, sep, count = text.rpartition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=N, got {text!r}")
    return name, _count(count)


#: The flags of a sequential stopping rule (each excludes ``--episodes``).
_RULE_FLAGS = ("target_failures", "rel_precision", "max_episodes", "min_episodes")


def _add_stopping_arguments(p: argparse.ArgumentParser, what: str, caps: bool = False) -> None:
    """``--episodes`` (a fixed count) or a sequential rule: ``--target-failures``, ``--rel-precision``,
    ``--min-episodes``, ``--max-episodes``; with ``caps``, ``--max-episodes-for NAME=N`` (repeatable)."""
    p.add_argument(
        "--episodes", type=_count, default=None, help=f"a fixed count of episodes {what} (default 1,000,000)"
    )
    p.add_argument(
        "--target-failures",
        type=_count,
        default=None,
        metavar="F",
        help="stop at the first block of 4096 episodes after which F failures are counted",
    )
    p.add_argument(
        "--rel-precision",
        type=_fraction,
        default=None,
        metavar="R",
        help="stop at the first block boundary where the 95%% Wilson half-width is <= R times P_fail",
    )
    p.add_argument(
        "--min-episodes", type=_count, default=None, metavar="M", help="no stop before M episodes (default 0)"
    )
    p.add_argument(
        "--max-episodes",
        type=_count,
        default=None,
        metavar="N",
        help="the cap of --target-failures / --rel-precision (default 1,000,000)",
    )
    if caps:
        p.add_argument(
            "--max-episodes-for",
            type=_cap,
            action="append",
            default=[],
            metavar="NAME=N",
            help="another cap (with --episodes: another count) for one scheme or spec, "
            "e.g. hc-search:info=shared=1e8 (repeatable)",
        )


def stopping_from_args(args: argparse.Namespace) -> tuple[int | None, StoppingRule | None]:
    """``(episodes, rule)`` from :func:`_add_stopping_arguments`' flags: a fixed count (rule None) or a
    sequential rule (episodes None). :raises ValueError: flags that exclude each other (one line)."""
    given = [f"--{f.replace('_', '-')}" for f in _RULE_FLAGS if getattr(args, f) is not None]
    if args.episodes is not None and given:
        raise ValueError(f"--episodes is a fixed count; it excludes {', '.join(given)}")
    if args.target_failures is None and args.rel_precision is None:
        if given:
            raise ValueError(f"{', '.join(given)} needs --target-failures or --rel-precision")
        return args.episodes, None
    rule = StoppingRule(
        max_episodes=args.max_episodes or 1_000_000,
        target_failures=args.target_failures,
        rel_precision=args.rel_precision,
        min_episodes=args.min_episodes or 0,
    )
    return None, rule


def _caps(args: argparse.Namespace) -> dict[str, int]:
    caps: dict[str, int] = {}
    for name, count in args.max_episodes_for:
        if name in caps:
            raise ValueError(f"--max-episodes-for names {name} twice")
        caps[name] = count
    return caps


def config_from_args(args: argparse.Namespace, skip: Sequence[str] = ()) -> GuideScoutConfig:
    """The :class:`GuideScoutConfig` the flags of :func:`add_config_arguments` name (validated there).

    :param args: parsed options. :param skip: fields left at their defaults (no flag of their own).
    """
    names = [f.name for f in dataclasses.fields(GuideScoutConfig) if f.name not in skip]
    return GuideScoutConfig(**{name: getattr(args, name) for name in names})


def _progress(args: argparse.Namespace) -> bool:
    return not args.no_progress and sys.stderr.isatty()


#: ``--device``'s help, shared by every command that plays checkpoints.
_DEVICE_HELP = (
    "where R-MADDPG checkpoints run: cpu (the default: the fused inference) or cuda, cuda:N (torch's "
    "modules on that GPU); the same as the spec option PATH.zip:device=DEVICE, given to every checkpoint "
    "spec without one. Heuristics and other learners' checkpoints ignore it (they run on the CPU)"
)


def _add_device_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default=None, metavar="DEVICE", help=_DEVICE_HELP)


def _looks_like_checkpoint(spec: str) -> bool:
    return spec.endswith(".zip") or ".zip:" in spec


def with_device(specs: Sequence[str], device: str | None) -> list[str]:
    """The policy specs with ``--device`` applied: every R-MADDPG checkpoint spec without a ``device``
    option gets ``device=DEVICE`` (``PATH.zip:device=cuda``, read by
    :func:`agents.loading.load_batched_policy`: the flag is that option, not a second path), after the
    device is checked (:func:`agents.loading.resolve_device`: one line where torch sees no GPU). ``cpu``
    adds nothing (a bare spec runs on the CPU: the same results, the same saved-evaluation keys). Other
    specs are returned as they are: heuristics, and other learners' checkpoints, which run on the CPU.

    :param specs: policy specs. :param device: the flag's value (None: not given).
    :raises ValueError: (one line) an unknown device, CUDA where torch has none, a spec whose own
        ``device`` option differs from the flag, or checkpoints without the learners' extra.
    """
    specs = list(specs)
    if device is None or not any(_looks_like_checkpoint(s) for s in specs):
        return specs
    try:
        from agents.loading import (
            RMADDPG_POLICY_MODULE,
            checkpoint_policy_module,
            resolve_device,
            split_checkpoint_spec,
        )
    except ImportError as exc:
        raise ValueError(f"--device needs the learners: {exc} (install them: {RL_EXTRA_HINT})") from None
    chosen = resolve_device(device)
    out = []
    for spec in specs:
        if not _looks_like_checkpoint(spec):
            out.append(spec)
            continue
        path, options = split_checkpoint_spec(spec)
        if checkpoint_policy_module(path) not in (None, RMADDPG_POLICY_MODULE):
            out.append(spec)  # another learner's checkpoint: its loader takes no device
            continue
        given = options.get("device")
        if given is not None:
            if resolve_device(given) != chosen:
                raise ValueError(f"{spec} names device {given!r}, and --device says {device!r}")
            out.append(spec)
        elif chosen.type == "cpu":
            out.append(spec)
        else:
            out.append(f"{spec}{',' if options else ':'}device={device}")
    return out


#: The config fields ``effcomm curves`` gives no flag of their own: the figures' axes and points set
#: them, and the world is the paper's; the channel's flags are eval's (``--channel``, ``--fading``,
#: ``--no-csi``, ``--bits``), ``pb`` is ``--pb-values`` / ``--fig2-pb``.
_CURVES_NO_FLAG = (
    "height",
    "width",
    "k",
    "steps_max",
    "snr_db",
    "reward_distance",
    "context",
    "snr_db_range",
    "observe_snr",
    "pb",
)
_FIG1_PBS = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)  # effcomm.curves.FIG1_PBS (not imported here)
_CURVES_DESCRIPTION = (
    "Fig. 1 (P_fail vs SNR) and Fig. 2 (P_fail vs steps_max at 0 dB) for every policy, as PNG and CSV. "
    "With --channel rayleigh Fig. 1 is against the average SNR; with --channel bsc/bec (no SNR) against "
    "pb (--pb-values) and Fig. 2 at --fig2-pb. Off AWGN the files are named by the channel "
    "(fig1_rayleigh-fast-csi.png, fig1_bsc-8.csv, ...; fig1.* and fig2.* stay AWGN's), their CSVs add "
    "the channel's columns, no converse is drawn (effcomm.limits bounds the AWGN channel), a policy that "
    "refuses the channel is skipped with a notice (an error when none is left), and --zoo draws the "
    "index's models of that channel (its channel column; an index without it is all AWGN)."
)


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, got {text!r}") from None
    if not 0.0 <= value <= 1.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be within [0, 1], got {text}")
    return value


def build_parser(with_train: bool = True) -> argparse.ArgumentParser:
    """The ``effcomm`` parser; ``with_train=False`` skips importing the training stack (torch)."""
    parser = _Parser(prog="effcomm", description="Effective communications: guide–scout MA-POMDP toolkit.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("eval", help="failure probability of a scheme over many episodes (one JSON object)")
    p.add_argument(
        "--policy", required=True, help="hc-mmse, hc-2phase, … (options: name:key=value) or model.zip"
    )
    add_config_arguments(p)
    _add_stopping_arguments(p, "")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed (default 0)")
    p.add_argument("--json", metavar="FILE", help="also write the result to FILE (atomically)")
    p.add_argument(
        "--state",
        metavar="FILE.npz",
        default=None,
        help="keep the finished episodes in FILE as the run goes; a rerun with the same policy, game, "
        "seed and rule continues from them (default: none)",
    )
    p.add_argument("--workers", type=_positive_int, default=1, help="worker processes (default 1)")
    p.add_argument(
        "--chunk-size", type=_positive_int, default=65536, help="episodes per chunk (whole blocks of 4096)"
    )
    _add_device_argument(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p = sub.add_parser(
        "curves",
        help="Fig. 1 (P_fail vs SNR) and Fig. 2 (P_fail vs steps_max): PNG + CSV",
        description=_CURVES_DESCRIPTION,
    )
    p.add_argument("--out", default="results/curves", help="output folder (default results/curves)")
    p.add_argument(
        "--policies",
        nargs="+",
        default=["hc-mmse", "hc-2phase"],
        help="policy specs drawn at every point (default hc-mmse hc-2phase)",
    )
    p.add_argument(
        "--zoo",
        metavar="INDEX.csv",
        help="also draw the learned models of a zoo index (runs/zoo/index.csv) of the figures' channel at "
        "the points they name",
    )
    p.add_argument(
        "--zoo-recipe",
        nargs="+",
        default=None,
        metavar="R",
        help="the index's recipes drawn (default: default; needs --zoo)",
    )
    p.add_argument(
        "--zoo-algo",
        nargs="+",
        default=None,
        metavar="A",
        help="the index's learners drawn (default: rmaddpg; recurrentppo too, say; needs --zoo)",
    )
    _add_stopping_arguments(p, "per point", caps=True)
    p.add_argument(
        "--json",
        action="store_true",
        help="print each evaluation as one JSON line on stdout as it finishes (default: a progress bar, "
        "then a summary table)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="evaluate every point again (default: reuse the evaluations saved in OUT/points/ by an "
        "earlier run with the same spec, checkpoint content, game, episodes and seed)",
    )
    p.add_argument("--seed", type=_nonneg_int, default=0)
    p.add_argument(
        "--snr-min", type=float, default=None, help="Fig. 1's lowest SNR in dB (default -10; not on bsc/bec)"
    )
    p.add_argument(
        "--snr-max", type=float, default=None, help="Fig. 1's highest SNR in dB (default 5; not on bsc/bec)"
    )
    p.add_argument(
        "--snr-step", type=float, default=None, help="Fig. 1's SNR step in dB (default 1; not on bsc/bec)"
    )
    p.add_argument(
        "--steps", type=_positive_int, nargs="+", default=[40, 45, 50, 55], help="Fig. 2 steps_max"
    )
    add_config_arguments(p, skip=_CURVES_NO_FLAG)
    p.add_argument(
        "--pb-values",
        type=_probability,
        nargs="+",
        default=None,
        metavar="P",
        help=f"bsc/bec: Fig. 1's pb values, a linear axis (default {' '.join(f'{x:g}' for x in _FIG1_PBS)})",
    )
    p.add_argument(
        "--fig2-pb",
        type=_probability,
        default=None,
        metavar="P",
        help="bsc/bec: Fig. 2's pb (default 0.1)",
    )
    p.add_argument(
        "--awgn-reference",
        action="store_true",
        help="rayleigh: also draw each policy on AWGN at Fig. 1's SNRs (dashed; its rows in Fig. 1's CSV "
        "with channel awgn)",
    )
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    p.add_argument(
        "--device",
        default=None,
        metavar="DEVICE",
        help=_DEVICE_HELP + "; with --zoo only cpu (the index's checkpoints are not given the flag)",
    )
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("rollout", help="draw one episode as a PNG")
    p.add_argument("--policy", required=True)
    add_config_arguments(p)
    _add_device_argument(p)
    p.add_argument("--seed", type=_nonneg_int, default=0)
    p.add_argument("--episode", type=_nonneg_int, default=0, help="episode index within the seed")
    p.add_argument(
        "--out", default=None, help="output PNG (default results/rollout.png unless only --gif is given)"
    )
    p.add_argument("--gif", default=None, metavar="FILE", help="also animate the episode as a GIF (FILE)")

    p = sub.add_parser(
        "constellations", help="what the guide sends vs g − p, split by ξ = 0 / 1 (PNG; played episodes)"
    )
    p.add_argument("--policy", required=True, help="hc-mmse, hc-2phase, … (name:key=value) or model.zip")
    add_config_arguments(p)
    p.add_argument("--episodes", type=_positive_int, default=2000, help="episodes to play (default 2000)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed (default 0)")
    p.add_argument("--max-points", type=_positive_int, default=6000, help="messages drawn per panel at most")
    p.add_argument("--out", default="results/constellations.png", help="output PNG")
    _add_device_argument(p)

    _add_sweep_parser(sub)

    p = sub.add_parser(
        "train",
        help="train R-MADDPG or RecurrentPPO (--algo), into runs/<algo>/<EnvId>_<N>/",
        description="Train a learner on the guide–scout game; --timesteps bounds the whole run's training "
        "work. The learners live in the agents package (the [rl] extra); this command imports them only "
        "when it runs.",
    )
    if with_train:
        try:
            from agents.frontend import add_arguments
        except ImportError as exc:  # the learners' extra (torch, SB3) is not installed
            p.set_defaults(_train_missing=f"{exc} (install the learners: {RL_EXTRA_HINT})")
        else:
            add_arguments(p)
    return parser


def _add_backend_arguments(p: argparse.ArgumentParser, workers: str) -> None:
    p.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="where to run (default local)"
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster: auto, HOST:PORT or ray://HOST:PORT (default RAY_ADDRESS, else a local instance)",
    )
    p.add_argument("--workers", type=_positive_int, default=None, help=workers)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="evaluate or train over a grid of points, here or on Ray")
    grid = p.add_subparsers(dest="sweep_command", required=True, parser_class=_Parser)

    e = grid.add_parser("eval", help="P_fail at every (policy, snr_db, steps_max): one CSV row each")
    e.add_argument("--policies", nargs="+", required=True, help="policy specs (name:key=value) or model.zip")
    e.add_argument("--snr-db", type=float, nargs="+", required=True, help="SNRs (dB)")
    e.add_argument("--steps-max", type=_positive_int, nargs="+", required=True, help="episode lengths")
    add_config_arguments(e, skip=("snr_db", "steps_max"))
    _add_stopping_arguments(e, "per point", caps=True)
    e.add_argument("--seed", type=_nonneg_int, default=0, help="seed (default 0)")
    e.add_argument(
        "--chunk-size", type=_positive_int, default=65536, help="episodes per task (whole blocks of 4096)"
    )
    e.add_argument(
        "--out",
        required=True,
        metavar="FILE.csv",
        help="the CSV, rewritten atomically as each point finishes; the finished points are kept in "
        "FILE.points/ and a rerun with the same arguments reuses them",
    )
    e.add_argument(
        "--fresh", action="store_true", help="evaluate every point again (default: reuse FILE.points/)"
    )
    _add_device_argument(e)
    _add_backend_arguments(e, "local: worker processes per point (default 1); ray: CPUs of a local instance")

    t = grid.add_parser("train", help="one effcomm train run per (snr_db, steps_max, seed); resumable")
    t.add_argument("--snr-db", type=float, nargs="+", required=True, help="SNRs (dB)")
    t.add_argument("--steps-max", type=_positive_int, nargs="+", required=True, help="episode lengths")
    t.add_argument("--seeds", type=_nonneg_int, nargs="+", required=True, help="seeds")
    t.add_argument(
        "--context",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the scout observes ξ (--no-context: the ablation)",
    )
    t.add_argument("--env-id", default=None, help="env id (default effcomm/GuideScout-v0, or its NoContext)")
    t.add_argument(
        "--hyperparams", nargs="+", default=[], metavar="KEY=VALUE", help="passed to effcomm train"
    )
    t.add_argument("--hyperparams-file", default=None, help="passed to effcomm train")
    t.add_argument("--threads", type=_positive_int, default=1, help="torch threads per run (Ray: its CPUs)")
    t.add_argument("--log-folder", default=None, help="root of the run folders (default runs/sweep)")
    _add_backend_arguments(t, "ray: CPUs of a local instance (local runs go one after the other)")


def _cmd_eval(args: argparse.Namespace) -> int:
    from effcomm.evaluation import EvalResult, failure_probability

    config = config_from_args(args)
    episodes, rule = stopping_from_args(args)
    (policy,) = with_device([args.policy], args.device)
    result = failure_probability(
        policy,
        config,
        episodes,
        args.seed,
        stopping=rule,
        chunk_size=args.chunk_size,
        workers=args.workers,
        progress=_progress(args),
        state=args.state,
    )
    assert isinstance(result, EvalResult)
    d = result.to_dict()
    if args.json:
        atomic_write_json(args.json, d)
    print(json.dumps(d))
    return 0


def _cmd_curves(args: argparse.Namespace) -> int:
    import numpy as np

    from effcomm.channel import CHANNELS, make_channel, validate_snr_db
    from effcomm.curves import (
        DEFAULT_ZOO_ALGOS,
        DEFAULT_ZOO_RECIPES,
        FIG1_PBS,
        FIG2_PB,
        CurvePoint,
        channel_words,
        fig1_axis,
        make_curves,
        sends_bits,
        summary_table,
    )

    base = config_from_args(args, skip=_CURVES_NO_FLAG)  # the channel (its flags validated there)
    binary = sends_bits(base)
    snr_flags = [f"--snr-{n}" for n in ("min", "max", "step") if getattr(args, f"snr_{n}") is not None]
    if binary and snr_flags:
        raise ValueError(
            f"{', '.join(snr_flags)}: the {base.channel} channel sends bits, it has no SNR (give --pb-values)"
        )
    for value, flag in ((args.pb_values, "--pb-values"), (args.fig2_pb, "--fig2-pb")):
        if value is not None and not binary:
            bitwise = " or ".join(name for name, kind in CHANNELS.items() if kind.sends_bits)
            raise ValueError(f"{flag} is for --channel {bitwise}, not {base.channel}")
    if args.awgn_reference and make_channel(base).fading is None:  # the same average SNR: fading only
        fading = " or ".join(name for name, kind in CHANNELS.items() if kind.fading is not None)
        raise ValueError(f"--awgn-reference is for --channel {fading}, not {base.channel}")
    snr_step = 1.0 if args.snr_step is None else args.snr_step
    if not snr_step > 0:
        raise ValueError(f"--snr-step must be > 0, got {snr_step}")
    lo = validate_snr_db(-10.0 if args.snr_min is None else args.snr_min)
    hi = validate_snr_db(5.0 if args.snr_max is None else args.snr_max)
    if hi < lo:
        raise ValueError("--snr-max must be >= --snr-min")
    snrs = [float(x) for x in np.round(np.arange(lo, hi + 1e-9, snr_step), 6)]
    pbs = list(FIG1_PBS if args.pb_values is None else args.pb_values)
    if len(set(pbs)) != len(pbs):
        raise ValueError(f"--pb-values names a value twice: {' '.join(f'{x:g}' for x in pbs)}")
    for given, flag in ((args.zoo_recipe, "--zoo-recipe"), (args.zoo_algo, "--zoo-algo")):
        if given is not None and args.zoo is None:
            raise ValueError(f"{flag} needs --zoo INDEX.csv")

    episodes, rule = stopping_from_args(args)
    caps = _caps(args)
    if args.zoo is not None and args.device not in (None, "cpu"):
        raise ValueError(f"--device {args.device} reaches the --policies specs only, not a --zoo index's")
    policies = with_device(args.policies, args.device)

    def log(point: CurvePoint) -> None:
        print(json.dumps(point.to_dict()), flush=True)  # one line per evaluation, learned ones too

    skipped: list[tuple[str, str]] = []

    def skip(spec: str, why: str) -> None:
        skipped.append((spec, why))
        if args.json:
            print(json.dumps({"skipped": spec, "why": why}), flush=True)

    paths = make_curves(
        args.out,
        policies,
        episodes,
        args.seed,
        stopping=rule,
        caps=caps,
        snrs=snrs,
        steps_list=args.steps,
        workers=args.workers,
        progress=_progress(args) and not args.json,
        on_result=log if args.json else None,
        zoo=args.zoo,
        zoo_recipes=args.zoo_recipe or DEFAULT_ZOO_RECIPES,
        zoo_algos=args.zoo_algo or DEFAULT_ZOO_ALGOS,
        reuse=not args.fresh,
        base=base,
        pbs=pbs,
        fig2_pb=FIG2_PB if args.fig2_pb is None else args.fig2_pb,
        awgn_reference=args.awgn_reference,
        on_skip=skip,
    )
    if args.json:
        print(json.dumps({k: str(v) for k, v in paths.items()}))
        return 0
    on = "" if base.channel == "awgn" else f" on {channel_words(base)}"
    figures = (("fig1_csv", fig1_axis(base), "Fig. 1"), ("fig2_csv", "steps_max", "Fig. 2"))
    for csv_key, x_field, title in figures:
        label = (rule or StoppingRule.fixed(episodes or 1_000_000)).describe()
        extra = ", other caps for " + ", ".join(f"{k} ({v:,})" for k, v in caps.items()) if caps else ""
        print(f"{title}{on}: P_fail, {label} a point{extra} (seed {args.seed})")
        print(summary_table(paths[csv_key], x_field) + "\n")
    for spec, why in skipped:
        print(f"skipped {spec}: {why}")
    print("wrote " + " ".join(str(v) for v in paths.values()))
    return 0


def _cmd_rollout(args: argparse.Namespace) -> int:
    from effcomm.rollout import rollout

    out = args.out if args.out is not None or args.gif is not None else "results/rollout.png"
    (policy,) = with_device([args.policy], args.device)
    trace = rollout(policy, config_from_args(args), args.seed, args.episode, out, gif=args.gif)
    print(json.dumps({"png": out, "gif": args.gif, "arrived": trace.arrived, "steps": trace.steps}))
    return 0


def _cmd_constellations(args: argparse.Namespace) -> int:
    from effcomm.constellations import constellations

    config = config_from_args(args)
    (policy,) = with_device([args.policy], args.device)
    messages = constellations(
        policy, config, args.out, episodes=args.episodes, seed=args.seed, max_points=args.max_points
    )
    summary = {"png": args.out, "policy": policy, "snr_db": config.snr_db, "episodes": args.episodes}
    print(json.dumps({**summary, "seed": args.seed, **messages.summary()}))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from effcomm import sweep

    def emit(record: dict) -> None:
        print(json.dumps(record), flush=True)

    if args.sweep_command == "eval":
        from effcomm.evaluation import check_counts

        points = sweep.eval_points(
            with_device(args.policies, args.device),
            args.snr_db,
            args.steps_max,
            config_from_args(args, skip=("snr_db", "steps_max")),
        )
        episodes, rule = stopping_from_args(args)
        caps = _caps(args)
        check_counts((rule.max_episodes if rule else episodes) or 1, args.seed, args.chunk_size, 1)
        backend = sweep.make_backend(args.backend, args.address, args.workers)
        try:
            results = sweep.sweep_eval(
                points,
                episodes,
                args.seed,
                backend,
                chunk_size=args.chunk_size,
                progress=_progress(args),
                on_result=lambda r: emit(r.to_dict()),
                stopping=rule,
                caps=caps,
                out=args.out,
                reuse=not args.fresh,
            )
        finally:
            backend.close()
        assert len(results) == len(points)  # and the CSV holds them all
        return 0
    jobs = sweep.train_jobs(
        args.snr_db,
        args.steps_max,
        args.seeds,
        context=args.context,
        env_id=args.env_id,
        hyperparams=args.hyperparams,
        hyperparams_file=args.hyperparams_file,
        threads=args.threads,
        log_folder=args.log_folder or sweep.TRAIN_LOG_FOLDER,
    )
    if args.workers is not None and args.backend == "local":
        raise ValueError("--workers is for --backend ray (local runs go one after the other)")
    backend = sweep.make_backend(args.backend, args.address, args.workers)
    try:
        records = sweep.sweep_train(jobs, backend, progress=_progress(args), on_record=emit)
    finally:
        backend.close()
    failed = [r for r in records if r["status"] == "failed"]
    if failed:
        first = failed[0]
        print(
            f"effcomm: error: {len(failed)} of {len(records)} runs failed "
            f"(first: {first['run_dir']}: {first['error']}; see its {sweep.TRAIN_LOG})",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    if getattr(args, "_train_missing", None):
        raise ValueError(f"training is unavailable: {args._train_missing}")
    try:  # the learners' extra, before any work starts
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ValueError(f"training is unavailable: {exc} (install the learners: {RL_EXTRA_HINT})") from None
    from agents.frontend import run

    return int(run(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``effcomm`` console script.

    :param argv: arguments (default ``sys.argv[1:]``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    # Only `train` (and the top-level help) needs the training stack; heuristics stay torch-free.
    with_train = not argv or argv[0] in ("train", "-h", "--help")
    parser = build_parser(with_train=with_train)
    args = parser.parse_args(argv)
    commands = {
        "eval": _cmd_eval,
        "curves": _cmd_curves,
        "rollout": _cmd_rollout,
        "constellations": _cmd_constellations,
        "train": _cmd_train,
        "sweep": _cmd_sweep,
    }
    try:
        return commands[args.command](args)
    except (ValueError, FileNotFoundError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"effcomm: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("effcomm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
