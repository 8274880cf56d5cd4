"""Decentralized execution of a trained R-MADDPG checkpoint (paper Sec. IV-B, "During testing …").

:func:`load_batched_policy` turns an ``RMADDPG`` zip into a :class:`effcomm.policies.BatchedPolicy`: the
trained guide π_θ1 and scout π_θ2 run as *separate* callables, each on its own observation (o₁ = (p, g),
o₂ = (m̂, p, ξ)) and its own memory (b₁, b₂), batched; the environment, not the policy, applies the channel
and its noise. On the CPU the actors run by default through :mod:`agents.rmaddpg.inference` (torch's
products into preallocated buffers, the GRU's pointwise part compiled: ``inference=fused``); torch's own
modules (``inference=torch``, any device, the path the committed figures were made with) remain an
option, also of a checkpoint spec: ``PATH.zip:inference=torch``, ``PATH.zip:device=cuda``.
A checkpoint trained on another channel than AWGN (its policy's ``channel``: Rayleigh, BSC, BEC) plays
through torch's modules (the fused path is written for AWGN's inputs: two message reals in, one complex
symbol out, no gain; ``inference=fused`` is refused for it in one line): the guide's ``bits`` reals on a
binary channel, the scout reading the game's m̂ (and h with receiver CSI). It is played only on the channel
it was trained for (:func:`agents.rmaddpg.rmaddpg.check_world`: name, fading, CSI and bits; the SNR and
``pb`` may differ), as only in its world.
An SNR-conditioned checkpoint (its observation space has
``snr_db``) is fed the SNR of the run: the config's ``snr_db`` in every row for a fixed SNR (no option
needed: every scheme knows the configured SNR), or each row's SNR from the observations when the config
draws it per episode (which then needs ``observe_snr``; without it the evaluation is refused rather than
played without the feature). :func:`play_episodes` runs any batched policy over a fixed
set of episodes through the evaluator (:func:`effcomm.evaluation.failure_probability`, the same episode
loop and P_fail aggregation) and adds the learning diagnostics used during training (median final
distance, fraction of episodes that reach ξ = 1).

Importing this module registers the checkpoint loader ``rmaddpg`` (``*.zip``) with the core
(:func:`effcomm.policies.register_loader`); the package also declares :func:`register` as the entry
point ``effcomm.loaders: rmaddpg``, so that ``effcomm eval --policy model.zip`` finds it without
importing the agents first.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, GuideScoutGame, ScoutObservation, linf
from effcomm.evaluation import EvalResult, failure_probability
from effcomm.policies import register_loader
from effcomm.runner import StepHook

if TYPE_CHECKING:
    from agents.rmaddpg import RMADDPG, RMADDPGPolicy
    from agents.rmaddpg.inference import FusedActor


RMADDPG_POLICY_MODULE = "agents.rmaddpg.policies"


#: Rows per forward call of the actors in :class:`RMADDPGBatchedPolicy` (a multiple of 16).
BLOCK_ROWS = 1024


def row_blocks(n: int, block: int | None) -> list[slice]:
    """Consecutive slices covering rows ``0 … n-1``, ``block`` rows each (one slice when ``block`` is None
    or ``n ≤ block``); a remainder of at most 16 rows joins the block before it.

    Why: one actor step over all running episodes at once streams arrays of up to 65536 × 192 floats (the
    GRU's gates) through memory several times; blocks of a thousand rows stay in the cache (measured in
    docs/results/speed-learners.md). A row's result does not depend on the rows that share its call: MKL's
    products and torch's pointwise kernels compute a row alike whatever the number of rows, except in
    calls of one or two rows (another kernel), which the merged remainder avoids (tested: identical
    episodes with and without blocks).

    :param n: rows. :param block: rows per block (a positive multiple of 16), or None.
    """
    if block is not None and (block <= 0 or block % 16):
        raise ValueError(f"block must be a positive multiple of 16, got {block}")
    if block is None or n <= block:
        return [slice(0, n)]
    starts = list(range(0, n, block))
    if n - starts[-1] <= 16:
        starts.pop()
    return [slice(a, b) for a, b in zip(starts, [*starts[1:], n], strict=True)]


#: How the actors run: ``"fused"`` (:mod:`agents.rmaddpg.inference`: torch's products into preallocated
#: buffers, the GRU's pointwise part compiled; CPU only) or ``"torch"`` (the networks' own modules, on any
#: device; the path the committed figures were made with).
INFERENCE_MODES = ("fused", "torch")


def resolve_device(device: str | torch.device | None) -> torch.device:
    """The evaluation's device: ``cpu`` (the default), ``cuda`` / ``cuda:N`` where torch sees a GPU.

    :raises ValueError: (one line) an unknown device, or CUDA asked for where torch has none.
    """
    if device is None:
        return torch.device("cpu")
    try:
        dev = torch.device(device)
    except RuntimeError as exc:
        raise ValueError(f"unknown device {device!r} ({exc}); use cpu or cuda") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            f"device {device!r} asked for, but torch {torch.__version__} sees no CUDA GPU; use device=cpu"
        )
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"unsupported device {device!r}; use cpu or cuda")
    return dev


class RMADDPGBatchedPolicy:
    """The guide and scout of an :class:`~agents.rmaddpg.policies.RMADDPGPolicy` as separate agents.

    :param policy: the trained policy (its online actors are used; the critic is not).
    :param name: name reported by the evaluator.
    :param block_rows: rows per forward call (:func:`row_blocks`; None: all running episodes in one call;
        ``"auto"``, the default: one call for the fused path, which splits its rows into cache-sized
        pieces itself, :data:`BLOCK_ROWS` for torch's modules); the episodes played are the same either way.
    :param inference: ``"fused"`` (the default on the CPU) or ``"torch"`` (:data:`INFERENCE_MODES`; the
        default for a policy on a GPU, where the fused path is refused). The two agree but for the last
        bits of float32 in the GRU's sigmoid and tanh and the head's tanh (measured in
        ``docs/results/speed-learners.md``).
    """

    def __init__(
        self,
        policy: RMADDPGPolicy,
        name: str = "rmaddpg",
        block_rows: int | None | Literal["auto"] = "auto",
        inference: str | None = None,
    ) -> None:
        self.policy = policy
        self.name = name
        self.device = policy.device
        awgn = getattr(policy, "channel_spec", {"name": "awgn"})["name"] == "awgn"
        if inference is None:
            inference = "fused" if self.device.type == "cpu" and awgn else "torch"
        if inference not in INFERENCE_MODES:
            raise ValueError(f"inference must be one of {', '.join(INFERENCE_MODES)}, got {inference!r}")
        if inference == "fused" and not awgn:
            raise ValueError(
                f"inference=fused runs AWGN policies only; this one was trained on the "
                f"{policy.channel_model.describe()} channel (use inference=torch)"
            )
        if inference == "fused" and self.device.type != "cpu":
            raise ValueError(f"inference=fused runs on the CPU; the policy is on {self.device} (use torch)")
        if block_rows == "auto":
            block_rows = None if inference == "fused" else BLOCK_ROWS
        row_blocks(0, block_rows)  # validates block_rows
        self.block_rows: int | None = block_rows
        self.inference = inference
        self._b1 = torch.zeros((0, policy.gru_size), device=self.device)
        self._b2 = torch.zeros((0, policy.gru_size), device=self.device)
        self._k = policy.k
        self._snr_db: float | None = None  # the run's fixed SNR, fed to an SNR-conditioned policy
        self._fused: tuple[FusedActor, FusedActor] | None = None
        if inference == "fused":
            from agents.rmaddpg.inference import FusedActor

            capacity = 0 if block_rows is None else block_rows + 16
            self._fused = (FusedActor(policy.guide_net, capacity), FusedActor(policy.scout_net, capacity))
            self._h1 = np.zeros((0, policy.gru_size), dtype=np.float32)
            self._h2 = np.zeros((0, policy.gru_size), dtype=np.float32)

    def warm_up(self, config: GuideScoutConfig) -> None:
        """Load (or compile, the first time) the fused path's kernels by playing a few episodes, so that
        the evaluator's worker processes, forked afterwards, start with them (the evaluator calls this;
        nothing to do for ``inference=torch``). :param config: the game to be evaluated."""
        if self._fused is None:
            return
        from effcomm.runner import run_episodes

        run_episodes(self, config, 0, 0, 64)

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Zero memories for ``n`` episodes of ``config``, whose world (H, W, k, context) must be the one
        the networks were trained for (SNR and steps_max may differ: the game applies the channel).

        :param n: number of episodes. :param config: the game's parameters.
        :raises ValueError: the checkpoint's world differs from the game's, or an SNR-conditioned
            checkpoint would not see the per-episode SNR (``snr_db_range`` without ``observe_snr``).
        """
        from agents.rmaddpg.rmaddpg import check_world

        check_world(self.policy, config, f"checkpoint {self.name}")
        if self.policy.observe_snr and config.snr_db_range is not None and not config.observe_snr:
            raise ValueError(
                f"checkpoint {self.name} is SNR-conditioned and the SNR is drawn per episode: "
                "evaluate with --observe-snr (or at a fixed --snr-db)"
            )
        self._snr_db = None if config.snr_db_range is not None else float(config.snr_db)
        if self._fused is not None:
            self._h1 = np.zeros((n, self.policy.gru_size), dtype=np.float32)
            self._h2 = np.zeros((n, self.policy.gru_size), dtype=np.float32)
        else:
            self._b1 = torch.zeros((n, self.policy.gru_size), device=self.device)
            self._b2 = torch.zeros((n, self.policy.gru_size), device=self.device)
        self._k = float(config.k)

    def _snr(self, rows: np.ndarray | None, n: int) -> torch.Tensor | None:
        """The SNR input ``(n, 1)`` of an SNR-conditioned policy (None for the others): the observation's
        per-row SNRs, else the run's fixed SNR in every row."""
        if not self.policy.observe_snr:
            return None
        if rows is not None:
            return self._tensor([rows])
        assert self._snr_db is not None, "reset() first"
        return torch.full((n, 1), self._snr_db, dtype=torch.float32, device=self.device)

    def _tensor(self, columns: list[np.ndarray]) -> torch.Tensor:
        return torch.from_numpy(np.stack(columns, axis=1).astype(np.float32)).to(self.device)

    def _snr_rows(self, rows: np.ndarray | None) -> np.ndarray:
        """The fused path's SNR input: the rows' SNRs, else the run's fixed SNR as a ``(1,)`` array (also
        for a policy that does not observe it: the kernels then ignore it)."""
        if rows is not None:
            return np.asarray(rows, dtype=np.float64)
        return np.array([0.0 if self._snr_db is None else self._snr_db])

    def _fused_guide(self, obs: GuideObservation) -> np.ndarray:
        from agents.rmaddpg.inference import guide_features, guide_head
        from agents.rmaddpg.policies import SNR_SCALE

        assert self._fused is not None
        actor, pol = self._fused[0], self.policy
        n = obs.px.shape[0]
        m = np.empty(n, dtype=np.complex128)
        snr = self._snr_rows(obs.snr_db)
        for s in row_blocks(n, self.block_rows):
            rows = s.stop - s.start
            snr_s = snr[s] if snr.shape[0] == n else snr
            guide_features(
                obs.px[s],
                obs.py[s],
                obs.gx[s],
                obs.gy[s],
                snr_s,
                pol.height,
                pol.width,
                pol.k,
                SNR_SCALE,
                actor.inputs(rows),
            )
            guide_head(actor.step(rows, self._h1[s]), m[s])
        return m

    def _fused_scout(self, obs: ScoutObservation) -> np.ndarray:
        from agents.rmaddpg.inference import scout_features, scout_head
        from agents.rmaddpg.policies import SNR_SCALE

        assert self._fused is not None
        actor, pol = self._fused[1], self.policy
        n = obs.px.shape[0]
        a = np.empty((n, 2), dtype=np.float64)
        snr = self._snr_rows(obs.snr_db)
        xi = np.asarray(obs.xi, dtype=bool)
        for s in row_blocks(n, self.block_rows):
            rows = s.stop - s.start
            snr_s = snr[s] if snr.shape[0] == n else snr
            scout_features(
                obs.mhat[s],
                obs.px[s],
                obs.py[s],
                xi[s],
                snr_s,
                pol.height,
                pol.width,
                pol.context,
                pol.observe_snr,
                SNR_SCALE,
                actor.inputs(rows),
            )
            scout_head(actor.step(rows, self._h2[s]), self._k, a[s])
        return a

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """π_θ1: complex messages ``(n,)`` (|m| ≤ 1) from o₁ = (p, g) and the guide's memory b₁ (a binary
        channel's ``(n, bits)`` reals, whose signs the game sends)."""
        if self._fused is not None:
            return self._fused_guide(obs)
        snr = self._snr(obs.snr_db, obs.px.shape[0])
        x = self._tensor([obs.px, obs.py, obs.gx, obs.gy])
        with torch.inference_mode():
            m, self._b1 = self._blocked(
                lambda s: self.policy.guide(x[s], self._b1[s], snr_db=None if snr is None else snr[s]),
                x.shape[0],
            )
        m64 = m.cpu().numpy().astype(np.float64)
        if self.policy.channel_model.bits:
            return m64
        return m64[:, 0] + 1j * m64[:, 1]

    def scout(self, obs: ScoutObservation) -> np.ndarray:
        """π_θ2: steps ``(n, 2)`` in world units from o₂ = (m̂, p, ξ) and the scout's memory b₂ (never g)."""
        if self._fused is not None:
            return self._fused_scout(obs)
        if self.policy.channel_model.bits:
            mhat = torch.from_numpy(np.asarray(obs.mhat, dtype=np.float32)).to(self.device)
        else:
            mhat = self._tensor([obs.mhat.real, obs.mhat.imag])
        gain: torch.Tensor | None = None
        if self.policy.scout_reads_h:
            if obs.h is None:
                raise ValueError(f"checkpoint {self.name}'s scout reads the fading gain: the game gives none")
            gain = self._tensor([obs.h.real, obs.h.imag])
        scout_obs = self._tensor([obs.px, obs.py, np.asarray(obs.xi, dtype=np.float64)])
        snr = self._snr(obs.snr_db, obs.px.shape[0])
        with torch.inference_mode():
            a, self._b2 = self._blocked(
                lambda s: self.policy.scout(
                    mhat[s],
                    scout_obs[s],
                    self._b2[s],
                    snr_db=None if snr is None else snr[s],
                    h=None if gain is None else gain[s],
                ),
                mhat.shape[0],
            )
        return self._k * a.cpu().numpy().astype(np.float64)

    def _blocked(
        self, step: Callable[[slice], tuple[torch.Tensor, torch.Tensor]], n: int
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One actor step over ``n`` rows, block by block (:func:`row_blocks`): the outputs and memories
        of the blocks, concatenated. :param step: the actor on one block of rows. :param n: rows."""
        parts = [step(s) for s in row_blocks(n, self.block_rows)]
        if len(parts) == 1:
            return parts[0]
        return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])

    def keep(self, mask: np.ndarray) -> None:
        """Drop the memories of the episodes that ended. :param mask: ``(n,)`` True for the ones kept."""
        if self._fused is not None:  # in place: the kept rows moved to the front of the same buffers
            from agents.rmaddpg.inference import compact_rows

            kept = np.ascontiguousarray(mask, dtype=bool)
            self._h1 = self._h1[: compact_rows(self._h1, kept)]
            self._h2 = self._h2[: compact_rows(self._h2, kept)]
            return
        idx = torch.from_numpy(np.flatnonzero(mask)).to(self.device)
        self._b1 = self._b1.index_select(0, idx)
        self._b2 = self._b2.index_select(0, idx)


def _fail(path: Path, why: str) -> ValueError:
    return ValueError(f"{path}: {why}")


def load_rmaddpg(path: str | Path) -> RMADDPG:
    """Load an R-MADDPG checkpoint, with a one-line ``ValueError`` for anything that is not one.

    :param path: the ``.zip`` written by ``RMADDPG.save`` (or the training CLI).
    :raises ValueError: missing file, not a readable zip (e.g. truncated), or another algorithm's model.
    """
    from agents.rmaddpg import RMADDPG

    p = Path(path)
    if not p.is_file():
        raise _fail(p, "checkpoint not found")
    try:
        with zipfile.ZipFile(p) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise _fail(p, f"corrupt checkpoint (bad member {bad})")
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise _fail(p, "not a Stable-Baselines3 checkpoint (no data/policy.pth)")
            data = json.loads(archive.read("data").decode("utf-8"))
    except (zipfile.BadZipFile, EOFError, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(p, f"unreadable or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "?") if isinstance(policy, dict) else "?"
    name = data.get("algorithm_name", RMADDPG.algorithm_name)
    if name != RMADDPG.algorithm_name or module != RMADDPG_POLICY_MODULE:
        raise _fail(p, f"not an R-MADDPG checkpoint (policy from {module})")
    try:
        return RMADDPG.load(p, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any failure to rebuild is a bad checkpoint
        raise _fail(p, f"cannot load R-MADDPG checkpoint ({type(exc).__name__}: {exc})") from None


#: Options of a checkpoint spec ``PATH.zip:key=value,…`` (:func:`load_batched_policy`).
SPEC_OPTIONS = ("inference", "device")


def split_checkpoint_spec(spec: str | Path) -> tuple[str, dict[str, str]]:
    """``PATH.zip:inference=torch,device=cuda`` → the path and its options (none for a bare path).

    :raises ValueError: an option that is not ``key=value`` or not one of :data:`SPEC_OPTIONS`.
    """
    text = str(spec)
    path, sep, rest = text.partition(".zip:")
    if not sep:
        return text, {}
    options: dict[str, str] = {}
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or key not in SPEC_OPTIONS:
            raise ValueError(
                f"bad checkpoint option {item!r} in {text!r}; expected key=value with key one of "
                f"{', '.join(SPEC_OPTIONS)}"
            )
        options[key] = value.strip()
    return path + ".zip", options


def load_batched_policy(path: str | Path) -> RMADDPGBatchedPolicy:
    """``effcomm eval --policy PATH.zip``: the checkpoint's guide and scout as a batched policy.

    The spec may carry options, ``PATH.zip:inference=torch,device=cuda``: ``inference`` ``fused`` (the
    CPU's default) or ``torch`` (the networks' own modules: the path the committed figures were made
    with; :data:`INFERENCE_MODES`), ``device`` ``cpu`` (the default) or ``cuda`` (torch's modules on
    the GPU, the same code as ``inference=torch``; refused in one line where torch sees no GPU).

    :param path: R-MADDPG checkpoint, optionally with options.
    :raises ValueError: see :func:`load_rmaddpg`, :func:`split_checkpoint_spec`, :func:`resolve_device`.
    """
    import multiprocessing

    file, options = split_checkpoint_spec(path)
    device = resolve_device(options.get("device"))
    inference = options.get("inference")
    if inference is not None and inference not in INFERENCE_MODES:
        raise ValueError(f"{path}: inference must be one of {', '.join(INFERENCE_MODES)}, got {inference!r}")
    if multiprocessing.parent_process() is not None:
        torch.set_num_threads(1)  # an evaluator worker: one thread each, the workers share the cores
    policy = _loaded_policy(file, device)
    # Default: fused on the CPU for an AWGN policy, torch's modules otherwise (RMADDPGBatchedPolicy).
    return RMADDPGBatchedPolicy(policy, name=f"rmaddpg:{Path(file).name}", inference=inference)


#: Policies loaded by :func:`load_batched_policy` in this process, by file (path, size, mtime) and device:
#: an evaluator worker builds a policy for each chunk it plays, from the same file.
_LOADED: dict[tuple[str, int, int, str], RMADDPGPolicy] = {}


def _loaded_policy(file: str, device: torch.device) -> RMADDPGPolicy:
    """The checkpoint's policy in evaluation mode on ``device``, loaded once per process and file version
    (the batched policies only read its actors)."""
    try:
        stat = Path(file).stat()
        key: tuple[str, int, int, str] | None = (
            str(Path(file).resolve()),
            stat.st_size,
            stat.st_mtime_ns,
            str(device),
        )
    except OSError:
        key = None  # load_rmaddpg gives the error
    if key is not None and key in _LOADED:
        return _LOADED[key]
    policy = load_rmaddpg(file).policy
    if device.type != "cpu":
        policy.to(device)
    policy.set_training_mode(False)
    if key is not None:
        _LOADED.clear()  # one checkpoint at a time: a sweep's next checkpoint replaces it
        _LOADED[key] = policy
    return policy


@dataclass
class PlayResult:
    """Outcome of :func:`play_episodes` over a fixed episode set."""

    episodes: int
    failures: int
    p_fail: float
    ci95: tuple[float, float]
    mean_steps: float
    median_final_distance: float
    frac_reached_xi: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def play_episodes(
    policy: Any, config: GuideScoutConfig, episodes: int, seed: int, chunk_size: int = 65536
) -> PlayResult:
    """Run a :class:`~effcomm.policies.BatchedPolicy` decentrally on episodes ``0 … episodes-1`` of ``seed``
    through the evaluator (:func:`~effcomm.evaluation.failure_probability`: its episode loop and its
    P_fail and Wilson interval), also measuring the final l∞ distance and whether ξ = 1 was reached.

    :param policy: the batched policy (``reset``/``guide``/``scout``/``keep``).
    :param config: the game.
    :param episodes: number of episodes.
    :param seed: episode stream.
    :param chunk_size: episodes per batch (rounded to whole stream blocks); does not change the result.
    """
    reached = np.zeros(episodes, dtype=bool)
    final = np.full(episodes, np.nan)

    def track(start: int, stop: int) -> StepHook:
        def hook(game: GuideScoutGame, _policy: Any, _m: np.ndarray, _a: Any) -> None:
            ids = start + game.ids
            d = linf(game.gx - game.px, game.gy - game.py)
            live = game.live
            reached[ids[live]] |= d[live] <= config.k / 2.0
            ended = game.just_finished
            final[ids[ended]] = d[ended]

        return hook

    result = failure_probability(
        policy, config, episodes, seed, chunk_size=chunk_size, on_chunk=track, tune_malloc=False
    )
    assert isinstance(result, EvalResult)
    return PlayResult(
        episodes=result.episodes,
        failures=result.failures,
        p_fail=result.p_fail,
        ci95=result.ci95,
        mean_steps=result.mean_steps,
        median_final_distance=float(np.nanmedian(final)),
        frac_reached_xi=float(reached.mean()),
    )


def checkpoint_policy_module(path: str | Path) -> str | None:
    """The module of the policy class an SB3 ``.zip`` was saved with (read from its ``data``), or None
    when the file is missing or unreadable. :param path: the checkpoint."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode("utf-8"))
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, UnicodeDecodeError, ValueError):
        return None
    policy = data.get("policy_class") if isinstance(data, dict) else None
    module = policy.get("__module__") if isinstance(policy, dict) else None
    return module if isinstance(module, str) else None


def _is_zip(spec: str) -> bool:
    """A ``.zip`` that is R-MADDPG's, or that cannot be read (its error is this loader's); another
    learner's readable zip is left to that learner's loader."""
    if not (spec.endswith(".zip") or Path(spec).suffix == ".zip" or ".zip:" in spec):
        return False
    try:
        path, _ = split_checkpoint_spec(spec)
    except ValueError:
        return True  # a bad option: this loader's error
    module = checkpoint_policy_module(path)
    return module is None or module == RMADDPG_POLICY_MODULE


def register() -> None:
    """Register the ``rmaddpg`` checkpoint loader (``*.zip``) with :mod:`effcomm.policies` (idempotent;
    the ``effcomm.loaders`` entry point)."""
    register_loader("rmaddpg", _is_zip, load_batched_policy, "R-MADDPG *.zip")


register()
