"""The paper's figures: failure probability vs SNR (Fig. 1) and vs steps_max (Fig. 2), as CSV and PNG.

Each point is a :func:`~effcomm.evaluation.failure_probability` run on the same seed (so the schemes
see the same episodes). The plots are log-scale with 95 % Wilson intervals; a point with no failure is
drawn at its upper confidence bound as a ``v`` marker. Channel-only converses from
:mod:`effcomm.limits` are drawn as reference lines, labelled with what they bound.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from effcomm.envs.config import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability
from effcomm.io import atomic_write, atomic_write_text

FIG1_SNRS = tuple(float(x) for x in np.arange(-10.0, 5.0 + 1e-9, 1.0))
FIG2_STEPS = (40, 45, 50, 55)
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
)


def sweep(
    policies: Sequence[str],
    configs: Sequence[GuideScoutConfig],
    episodes: int,
    seed: int,
    workers: int = 1,
    progress: bool = False,
    on_result: Callable[[EvalResult], None] | None = None,
) -> list[EvalResult]:
    """Evaluate every policy at every config.

    :param policies: policy specs.
    :param configs: game parameters of each point.
    :param episodes: episodes per point.
    :param seed: seed shared by all points.
    :param workers: worker processes per point.
    :param progress: progress bars.
    :param on_result: called after each point (e.g. to log).
    """
    results = []
    for spec in policies:
        for cfg in configs:
            r = failure_probability(spec, cfg, episodes, seed, workers=workers, progress=progress)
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
        d = {**r.config, **r.to_dict()}
        d["ci95_lo"], d["ci95_hi"] = r.ci95
        writer.writerow([d[f] for f in fields])
    return buf.getvalue()


def _plot(
    results: Sequence[EvalResult],
    xkey: str,
    xlabel: str,
    title: str,
    bounds: dict[str, tuple[np.ndarray, np.ndarray]],
    path: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 6.0))
    floor = 1.0
    for spec in dict.fromkeys(r.policy for r in results):
        rows = sorted((r for r in results if r.policy == spec), key=lambda r: getattr(r, xkey))
        x = np.array([getattr(r, xkey) for r in rows], dtype=float)
        p = np.array([r.p_fail for r in rows])
        lo = np.array([r.ci95[0] for r in rows])
        hi = np.array([r.ci95[1] for r in rows])
        pos = p > 0
        (line,) = ax.plot(x[pos], p[pos], "o-", label=spec, ms=4)
        ax.errorbar(
            x[pos],
            p[pos],
            yerr=[p[pos] - lo[pos], hi[pos] - p[pos]],
            fmt="none",
            ecolor=line.get_color(),
            capsize=2,
        )
        if (~pos).any():
            ax.plot(x[~pos], hi[~pos], "v", color=line.get_color(), ms=6)
        floor = min(floor, float(np.min(np.where(pos, lo, hi))) if len(p) else floor)
    for label, (bx, by) in bounds.items():
        keep = by > 0
        ax.plot(bx[keep], by[keep], "--", lw=1.2, label=label)
    ax.set_yscale("log")
    ax.set_ylim(bottom=max(floor / 3.0, 1e-7), top=1.5)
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


def make_curves(
    out_dir: str | Path,
    policies: Sequence[str] = ("hc-mmse", "hc-2phase"),
    episodes: int = 1_000_000,
    seed: int = 0,
    snrs: Sequence[float] = FIG1_SNRS,
    steps_list: Sequence[int] = FIG2_STEPS,
    fig1_steps: int = 45,
    fig2_snr: float = 0.0,
    base: GuideScoutConfig | None = None,
    workers: int = 1,
    progress: bool = False,
    on_result: Callable[[EvalResult], None] | None = None,
) -> dict[str, Path]:
    """Compute Fig. 1 and Fig. 2 and write ``fig1.csv``, ``fig1.png``, ``fig2.csv``, ``fig2.png``.

    :param out_dir: output folder.
    :param policies: policy specs to draw.
    :param episodes: episodes per point.
    :param seed: seed shared by all points.
    :param snrs: Fig. 1 SNR grid (dB).
    :param steps_list: Fig. 2 steps_max values.
    :param fig1_steps: steps_max of Fig. 1.
    :param fig2_snr: SNR of Fig. 2.
    :param base: base game parameters (world size, k).
    :param workers: worker processes per point.
    :param progress: progress bars.
    :param on_result: callback per point.
    """
    out = Path(out_dir)
    base = base or GuideScoutConfig()
    n_messages = (base.height + 1) * (base.width + 1)
    fig1_cfgs = [base.replace(snr_db=s, steps_max=fig1_steps) for s in snrs]
    fig2_cfgs = [base.replace(snr_db=fig2_snr, steps_max=n) for n in steps_list]
    fig1 = sweep(policies, fig1_cfgs, episodes, seed, workers, progress, on_result)
    fig2 = sweep(policies, fig2_cfgs, episodes, seed, workers, progress, on_result)
    paths = {
        "fig1_csv": atomic_write_text(out / "fig1.csv", results_csv(fig1)),
        "fig2_csv": atomic_write_text(out / "fig2.csv", results_csv(fig2)),
    }
    snr_axis = np.linspace(min(snrs), max(snrs), 61)
    _plot(
        fig1,
        "snr_db",
        "SNR (dB)",
        f"Fig. 1: P(fail), steps_max = {fig1_steps}, {episodes:,} episodes",
        _bounds_vs_snr(snr_axis, fig1_steps, n_messages),
        out / "fig1.png",
    )
    steps_axis = np.arange(min(steps_list), max(steps_list) + 1)
    _plot(
        fig2,
        "steps_max",
        "steps_max",
        f"Fig. 2: P(fail), SNR = {fig2_snr:g} dB, {episodes:,} episodes",
        _bounds_vs_steps(steps_axis, fig2_snr, n_messages),
        out / "fig2.png",
    )
    paths["fig1_png"] = out / "fig1.png"
    paths["fig2_png"] = out / "fig2.png"
    return paths
