"""HC (Search): all options off is HC (2 Phase) exactly; each option switches; the grid posterior is the
brute-force posterior; no cell is visited twice; power; the scout's memory is not written by the guide;
and at −30 dB it still fails."""

import math

import numpy as np
import pytest

from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability
from effcomm.heuristics.search import HeuristicSearch, SearchOptions
from effcomm.heuristics.search_store import StoreArrays
from effcomm.policies import make_policy
from effcomm.runner import run_episodes

ALL_OFF = "hc-search:search=false,residual=false,xi_split=false"
ONLY = {
    "search": "hc-search:search=true,residual=false,xi_split=false",
    "residual": "hc-search:search=false,residual=true,xi_split=false",
    "xi_split": "hc-search:search=false,residual=false,xi_split=true",
}


def _outcomes(spec, cfg, n, seed):
    r, out = failure_probability(spec, cfg, n, seed=seed, return_outcomes=True)
    return r, out


def _assert_same_episodes(a, b):
    """Two EpisodeOutcomes agree episode for episode."""
    for field in ("steps", "arrived", "power_sum", "power_max"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


@pytest.mark.parametrize("snr", [-5.0, 0.0])
def test_all_off_is_hc_2phase_exactly(snr):
    cfg = GuideScoutConfig(snr_db=snr)
    _, a = _outcomes(ALL_OFF, cfg, 4096, 11)
    _, b = _outcomes("hc-2phase", cfg, 4096, 11)
    _assert_same_episodes(a, b)


def test_each_option_switches_and_power_is_bounded():
    cfg = GuideScoutConfig(snr_db=-2.5)
    n, seed = 4096, 12
    base_r, base = _outcomes("hc-2phase", cfg, n, seed)
    full_r, full = _outcomes("hc-search", cfg, n, seed)
    one_off = ["hc-search:search=false", "hc-search:residual=false", "hc-search:xi_split=false"]
    for spec in [*ONLY.values(), *one_off]:
        r, out = _outcomes(spec, cfg, n, seed)
        assert r.max_power <= 1.0
        assert not np.array_equal(out.steps, base.steps), spec
        assert not np.array_equal(out.steps, full.steps), spec
    assert full_r.max_power <= 1.0
    assert full_r.failures < base_r.failures


@pytest.mark.parametrize("snr", [-5.0, -2.5, 0.0])
@pytest.mark.parametrize(
    "options",
    [{}, {"residual": False}, {"search": False}, {"xi_split": False}, {"residual": False, "search": False},
     {"split_below": 0.6}],
)
def test_compiled_backend_plays_the_numpy_reference_exactly(snr, options):
    """The numba kernels are a faster implementation of the same scheme: episode for episode, the same
    steps, arrivals and powers as the whole-array numpy reference (backend="numpy")."""
    cfg = GuideScoutConfig(snr_db=snr)
    a = run_episodes(HeuristicSearch(SearchOptions(backend="numpy", **options)), cfg, 21, 0, 2048)
    b = run_episodes(HeuristicSearch(SearchOptions(backend="numba", **options)), cfg, 21, 0, 2048)
    _assert_same_episodes(a, b)


@pytest.mark.parametrize("k", [6.0, 80.0])
def test_compiled_backend_matches_the_reference_for_other_windows(k):
    """Narrow and wide windows (S = 7 and S = 81 cells per axis: rows shorter than the pairwise-sum
    block, and more cells than a 64-bit mask holds) play the same episodes on both backends."""
    cfg = GuideScoutConfig(snr_db=-2.5, k=k)
    a = run_episodes(HeuristicSearch(SearchOptions(backend="numpy")), cfg, 5, 0, 1024)
    b = run_episodes(HeuristicSearch(SearchOptions(backend="numba")), cfg, 5, 0, 1024)
    _assert_same_episodes(a, b)


def test_workers_and_warm_up_change_no_result():
    cfg = GuideScoutConfig(snr_db=-2.5)
    a = failure_probability("hc-search", cfg, 8192, seed=4, workers=1, chunk_size=4096)
    b = failure_probability("hc-search", cfg, 8192, seed=4, workers=2, chunk_size=4096)
    assert (a.failures, a.mean_steps, a.mean_power) == (b.failures, b.mean_steps, b.mean_power)


def test_options_are_validated():
    for spec in ["hc-search:search=maybe", "hc-search:split_below=2", "hc-search:residual=ternary",
                 "hc-search:unknown=1", "hc-search:backend=cuda"]:
        with pytest.raises(ValueError):
            make_policy(spec)


@pytest.mark.parametrize("spec", ["hc-search", ONLY["search"]])
def test_visited_cells_are_never_revisited(spec):
    """In phase 2 every position is a distinct cell, different from the cell it started phase 2 on."""
    cfg = GuideScoutConfig(snr_db=-5.0)
    visits: dict[int, list[tuple[float, float]]] = {}
    pol = HeuristicSearch(SearchOptions(**_options(spec)))

    def hook(game, policy, m, a):
        for r in np.flatnonzero(policy.win):
            e = int(game.ids[r])
            if e not in visits:  # entering now: the cell it stood on before this move counts as visited
                visits[e] = [tuple(float(v) for v in policy.visited_cells(r)[0])]
            visits[e].append((float(game.px[r]), float(game.py[r])))

    _run_with_ids(pol, cfg, 5, 4096, hook)
    assert len(visits) > 1000
    n_pos = 0
    for e, pos in visits.items():
        cells = [p for p in pos if p[0] == np.rint(p[0]) and p[1] == np.rint(p[1])]
        n_pos += len(cells)
        assert len(set(cells)) == len(cells), (e, cells)
    assert n_pos > 5000


def _options(spec):
    from effcomm.policies import parse_spec

    return parse_spec(spec)[1]


class _Recorder(HeuristicSearch):
    """Records, per episode id, what the scout saw and the symbol map it used in the grid phase."""

    def __init__(self, **kw):
        super().__init__(SearchOptions(**kw))
        self.log: dict[int, dict] = {}
        self.ids = None

    def scout(self, obs):
        pre = {}
        st = self.store.a
        if st.wrow.size:
            for q, r in enumerate(st.wrow):
                pre[int(r)] = dict(cut=st.cut[q].copy(), c3=st.c3[q].copy(), sax=int(st.sax[q]),
                                   amp=st.amp[q].copy())
        d_used = self.d_used.copy()
        win_before = self.win.copy()
        out = super().scout(obs)
        for r in np.flatnonzero(self.win):
            e = int(self.ids[r])
            if not win_before[r]:
                lam = self.lam[r]
                self.log[e] = dict(mu=(self.wx[r] / lam, self.wy[r] / lam), lam=lam, steps=[],
                                   p_entry=(obs.px[r], obs.py[r]))
                continue
            self.log[e]["steps"].append(dict(mhat=complex(obs.mhat[r]), p=(obs.px[r], obs.py[r]),
                                             xi=bool(obs.xi[r]), d=float(d_used[r]), **pre[r]))
        return out


def _brute_force(rec, cfg, positions, residual, search):
    """Exact posterior on the grid cells around the entry position, from first principles."""
    px0, py0 = rec["p_entry"]
    h = cfg.k / 2.0
    xs = np.arange(max(0, math.ceil(px0 - h) - 3), min(cfg.height, math.floor(px0 + h) + 3) + 1)
    ys = np.arange(max(0, math.ceil(py0 - h) - 3), min(cfg.width, math.floor(py0 + h) + 3) + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    X, Y = X.astype(float), Y.astype(float)
    mux, muy = rec["mu"]
    logp = -0.5 * rec["lam"] * ((X - mux) ** 2 + (Y - muy) ** 2)
    # ξ = 1 at the entry position.
    logp[np.maximum(np.abs(X - px0), np.abs(Y - py0)) > h] = -np.inf
    for st in rec["steps"]:
        px, py = st["p"]
        inside = np.maximum(np.abs(X - px), np.abs(Y - py)) <= h
        logp[inside != st["xi"]] = -np.inf
        if residual:
            ix = X - st["ox"]
            iy = Y - st["oy"]
            sx = np.where(ix > st["cut"][0], 1.0, -1.0)
            sy = np.where(iy > st["cut"][1], 1.0, -1.0)
            c3 = st["c3"]
            if st["sax"] == 0:
                sx = np.where(((ix > c3[0]).astype(int) + (ix > c3[1]) + (ix > c3[2])) % 2 == 1, 1.0, -1.0)
            if st["sax"] == 1:
                sy = np.where(((iy > c3[0]).astype(int) + (iy > c3[1]) + (iy > c3[2])) % 2 == 1, 1.0, -1.0)
            s = st["amp"][0] * sx + 1j * st["amp"][1] * sy
        else:
            s = st["d"] * ((X - px) + 1j * (Y - py))
        logp += -np.abs(st["mhat"] - s) ** 2 / cfg.noise_var
    if search:
        for px, py in positions:
            sel = (X == np.rint(px)) & (Y == np.rint(py))
            logp[sel] = -np.inf
    logp -= logp.max()
    p = np.exp(logp)
    return p / p.sum(), xs, ys


@pytest.mark.parametrize("spec", ["hc-search", "hc-search:residual=false", "hc-search:search=false"])
def test_grid_posterior_matches_brute_force(spec):
    cfg = GuideScoutConfig(snr_db=-5.0)
    opts = _options(spec)
    pol = _Recorder(**opts)
    checked = [0]
    positions: dict[int, list] = {}
    origin: dict[int, tuple[float, float]] = {}

    def hook(game, policy, m, a):
        for q, r in enumerate(policy.store.a.wrow):
            e = int(game.ids[r])
            rec = policy.log.get(e)
            if rec is None:
                continue
            if e not in positions:
                positions[e] = [rec["p_entry"]]
                origin[e] = (policy.store.a.ox[q], policy.store.a.oy[q])
            positions[e].append((game.px[r], game.py[r]))
            if e % 97 != 0 or len(rec["steps"]) < 1 or game._terminated[r]:
                continue  # (an episode that just ended has its last cell excluded: nothing is left)
            for st in rec["steps"]:
                st["ox"], st["oy"] = origin[e]
            got, x0, y0 = policy.posterior(np.array([r]))
            want, xs, ys = _brute_force(rec, cfg, positions[e], policy.options.residual,
                                      policy.options.search)
            full = np.zeros((xs.size, ys.size))
            S = got.shape[1]
            for i in range(S):
                for j in range(S):
                    xi_, yj = x0[0] + i, y0[0] + j
                    if xs[0] <= xi_ <= xs[-1] and ys[0] <= yj <= ys[-1]:
                        full[int(xi_ - xs[0]), int(yj - ys[0])] = got[0, i, j]
            tv = 0.5 * np.abs(full - want).sum()
            assert tv < 1e-9, (e, len(rec["steps"]), tv)
            checked[0] += 1

    _run_with_ids(pol, cfg, 6, 2048, hook)
    assert checked[0] > 50


def _run_with_ids(pol, cfg, seed, n, hook):
    """run_episodes, keeping pol.ids equal to the game's running ids at every scout call."""
    from effcomm.envs import GuideScoutGame

    game = GuideScoutGame.from_seed(cfg, seed, 0, n, compute_reward=False)
    pol.reset(n, cfg)
    for _ in range(cfg.steps_max):
        pol.ids = game.ids
        m = pol.guide(game.guide_observation())
        game.transmit(m)
        a = pol.scout(game.scout_observation())
        game.move(a)
        hook(game, pol, m, a)
        keep = game.drop_finished()
        if keep is not None:
            if game.n_running == 0:
                break
            pol.keep(keep)


def test_guide_does_not_write_the_scouts_memory():
    """The guide reads the scout's memory (shared belief) but never writes it: with residual on, the only
    g-dependent input of the scout is the channel output."""
    cfg = GuideScoutConfig(snr_db=-2.5)
    pol = HeuristicSearch()
    scout_memory = ("b2x", "b2y", "b1x", "b1y", "lam", "wx", "wy", "scout_phase2", "win", "wrow", "Px", "Py",
                    "ox", "oy", "sup", "vi", "vj", "vn", "cut", "c3", "sax", "amp")
    seen = [0]
    orig = pol.guide

    def memory(k):
        return getattr(pol.store.a if k in StoreArrays._fields else pol, k)

    def guide(obs):
        before = {k: memory(k).copy() for k in scout_memory}
        m = orig(obs)
        for k in scout_memory:
            np.testing.assert_array_equal(memory(k), before[k], err_msg=k)
        seen[0] += int(pol.win.sum())
        return m

    pol.guide = guide
    run_episodes(pol, cfg, 8, 0, 4096)
    assert seen[0] > 1000


def test_minus_30_db_still_fails():
    r = failure_probability("hc-search", GuideScoutConfig(snr_db=-30.0), 2048, seed=9)
    assert isinstance(r, EvalResult)
    # p_fail ≥ 0.8 with 4.5 binomial standard deviations to spare at the boundary.
    assert r.failures / r.episodes >= 0.8 + 4.5 * math.sqrt(0.8 * 0.2 / r.episodes)
    assert r.max_power <= 1.0


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_store_compaction_keeps_the_rows_of_the_kept_episodes(backend):
    """SearchStore.keep drops the rows of the ended episodes, keeps every other row's fields as they
    were (rows in no particular order) and renumbers the episodes; both backends' row copies agree."""
    from effcomm.heuristics.search import make_backend
    from effcomm.heuristics.search_store import SearchStore

    rng = np.random.default_rng(3)
    n, size = 50, 7
    store = SearchStore(n, size, make_backend(backend).move_rows)
    episodes = rng.permutation(n)[:30]
    for part in np.split(episodes, [12, 20]):  # three entries, as when episodes enter phase 2
        new = store.extend(part.size)
        for f in new:
            f[...] = rng.integers(-100, 100, size=f.shape).astype(f.dtype)
        new.wrow[:] = part
    store.reserve_visit(0, len(store))  # no list is full: nothing changes
    before = {int(e): [f[q].copy() for f in store.a] for q, e in enumerate(store.a.wrow)}
    mask = rng.random(n) < 0.5
    store.keep(mask)
    renumber = np.cumsum(mask) - 1
    expected = {int(renumber[e]): rows for e, rows in before.items() if mask[e]}
    assert sorted(int(e) for e in store.a.wrow) == sorted(expected)
    for q, e in enumerate(store.a.wrow):
        fields = zip(StoreArrays._fields, store.a, expected[int(e)], strict=True)
        for name, f, want in list(fields)[1:]:  # all but wrow, renumbered
            np.testing.assert_array_equal(f[q], want, err_msg=name)


def test_search_options_are_a_validated_dataclass():
    opts = SearchOptions(split_below="0.6", residual=False)  # type: ignore[arg-type]  (spec strings)
    assert opts.split_below == 0.6 and not opts.residual and opts.active and opts.two_phase
    assert not SearchOptions(search=False, residual=False, xi_split=False).active
    for bad in ({"two_phase": False}, {"gain": "median"}, {"xi_split": "yes"}, {"split_below": "x"}):
        with pytest.raises(ValueError):
            SearchOptions(**bad)
