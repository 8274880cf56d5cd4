"""HC (Bits) on the binary channels and the pilot receiver of decentralized HC on block fading without
CSI: exact decoding without errors, the noiseless behaviour, halves that read only their own
observations, refusals, the pilot's estimate of h, and one or two workers alike."""

import math

import numpy as np
import pytest

from effcomm.envs import GuideObservation, GuideScoutConfig, GuideScoutGame, ScoutObservation
from effcomm.envs.streams import ArrayNoise
from effcomm.evaluation import failure_probability
from effcomm.heuristics import DecentralizedHC
from effcomm.heuristics.binary import BitRules, HCBits, copy_error
from effcomm.policies import make_policy, policy_names
from effcomm.runner import run_episodes

BSC = GuideScoutConfig(channel="bsc", bits=8, pb=0.1)
BEC = GuideScoutConfig(channel="bec", bits=8, pb=0.3)


def _treasures(cfg, seed, n):
    game = GuideScoutGame.from_seed(cfg, seed, 0, n)
    return np.stack([game.gx, game.gy], axis=1)


def _play(policy, cfg, g, eps, on_step=None):
    """Episodes with treasures ``g`` and the channel's normals ``eps`` (steps, n, bits); per step the
    observations each half saw, what it did and the rows kept (None: all)."""
    game = GuideScoutGame(cfg, g.astype(np.int64), ArrayNoise(eps))
    policy.reset(g.shape[0], cfg)
    trace = []
    for _ in range(cfg.steps_max):
        o1 = game.guide_observation()
        m = policy.guide(o1)
        game.transmit(m)
        o2 = game.scout_observation()
        a = policy.scout(o2)
        if on_step is not None:
            on_step(policy, game)
        game.move(a)
        keep = game.drop_finished()
        if keep is not None:
            policy.keep(keep)
        trace.append((o1, m.copy(), o2, np.stack(a, axis=1), keep))
        if game.ids.size == 0:
            break
    return game.outcomes, trace


def _normals(cfg, seed, n):
    return np.random.default_rng(seed).standard_normal((cfg.steps_max, n, cfg.bits))


def test_registered_and_options():
    assert "hc-bits" in policy_names()
    policy = make_policy("hc-bits:far_error=0.01,near_error=0.05,max_copies=9")
    assert isinstance(policy, HCBits) and policy.rules == BitRules(0.01, 0.05, 9)
    assert policy.shared_knowledge == ""
    with pytest.raises(ValueError, match="unknown option"):
        make_policy("hc-bits:gain=1")
    with pytest.raises(ValueError, match="must be a number"):
        make_policy("hc-bits:far_error=x")
    with pytest.raises(ValueError, match="within"):
        BitRules(far_error=0.0)


def test_copies_meet_their_error_target():
    rules = BitRules()
    assert rules.copies("bsc", 0.0, 1e-3) == rules.copies("bec", 0.0, 1e-3) == 1
    for channel, pb in (("bsc", 0.05), ("bsc", 0.2), ("bec", 0.5)):
        r = rules.copies(channel, pb, 1e-3)
        assert copy_error(channel, pb, r) <= 1e-3
        smaller = r - (2 if channel == "bsc" else 1)
        assert smaller < 1 or copy_error(channel, pb, smaller) > 1e-3
    # the majority of three copies on the BSC: 3p²(1 − p) + p³
    assert copy_error("bsc", 0.1, 3) == pytest.approx(3 * 0.01 * 0.9 + 0.001)
    assert BitRules(max_copies=5).copies("bsc", 0.4, 1e-9) == 5


@pytest.mark.parametrize("channel", ["bsc", "bec"])
def test_whole_frame_in_one_step_goes_straight_at_pb_0(channel):
    # 64 uses carry the 20 bits of the first frame three times over: the scout knows g after step 1
    # and needs exactly ceil(‖g − p⁽⁰⁾‖∞ / k) steps (one for a treasure under the start).
    cfg = GuideScoutConfig(channel=channel, bits=64, pb=0.0)
    n = 3000
    out = run_episodes(make_policy("hc-bits"), cfg, 4, 0, n)
    g = _treasures(cfg, 4, n)
    dist = np.abs(g - np.asarray(cfg.start)).max(axis=1)
    assert out.arrived.all()
    np.testing.assert_array_equal(out.steps, np.maximum(np.ceil(dist / cfg.k), 1))


@pytest.mark.parametrize("bits", [1, 3, 8])
@pytest.mark.parametrize("channel", ["bsc", "bec"])
def test_decoding_is_exact_at_pb_0(channel, bits):
    # Once a row's first pass is through, its decoded cell is the treasure, and every episode arrives.
    cfg = GuideScoutConfig(channel=channel, bits=bits, pb=0.0)
    n = 512
    g = _treasures(cfg, 6, n)
    checked = []

    def check(policy, game):
        record, target = policy.scout_half.record, policy.scout_half.target
        through = record.used >= record.schedule.length[record.nb[:, 0], record.nb[:, 1]]
        live = game.live & through
        np.testing.assert_array_equal(target[live], game.g[live])
        checked.append(int(live.sum()))

    out, _ = _play(make_policy("hc-bits"), cfg, g, _normals(cfg, 6, n), check)
    assert out.arrived.all() and sum(checked) > n // 4
    # 20 bits at `bits` a step, then the way there: never more than the bits' steps plus the walk
    dist = np.abs(g - np.asarray(cfg.start)).max(axis=1)
    assert np.all(out.steps <= math.ceil(20 / bits) + np.ceil((dist + cfg.height / 2) / cfg.k))


def test_bec_decisions_are_never_wrong():
    # An unerased copy is exact: wherever every bit of a frame has one, the target is the treasure.
    n = 1024
    g = _treasures(BEC, 7, n)
    hits = []

    def check(policy, game):
        half = policy.scout_half
        nb = half.record.nb
        active = np.arange(half.sums.shape[2])[None, None, :] < nb[:, :, None]
        known = np.all((half.sums != 0) | ~active, axis=(1, 2)) & game.live
        np.testing.assert_array_equal(half.target[known], game.g[known])
        hits.append(int(known.sum()))

    out, _ = _play(make_policy("hc-bits"), BEC, g, _normals(BEC, 7, n), check)
    assert sum(hits) > n // 2 and out.arrived.mean() > 0.99


def _arrays(obj, depth=3):
    out = []
    for v in vars(obj).values():
        if isinstance(v, np.ndarray):
            out.append(v)
        elif depth > 0 and hasattr(v, "__dict__") and not isinstance(v, type):
            out += _arrays(v, depth - 1)
    return out


@pytest.mark.parametrize("cfg", [BSC, BEC], ids=["bsc", "bec"])
def test_halves_share_no_state(cfg):
    policy = HCBits()
    g = _treasures(cfg, 8, 64)
    _play(policy, cfg, g, _normals(cfg, 8, 64))
    guide, scout = _arrays(policy.guide_half), _arrays(policy.scout_half)
    assert len(guide) >= 8 and len(scout) >= 9
    assert not any(np.shares_memory(x, y) for x in guide for y in scout)


@pytest.mark.parametrize("cfg", [BSC, BEC], ids=["bsc", "bec"])
def test_scout_half_reads_only_its_observations(cfg):
    # The same o₂ history with a different treasure (so a different guide state) gives the same moves.
    n = 256
    g = _treasures(cfg, 11, n)
    _, trace = _play(HCBits(), cfg, g, _normals(cfg, 11, n))
    other = HCBits()
    other.reset(n, cfg)
    g2 = (g + 37) % (cfg.height + 1)
    for o1, _, o2, a, keep in trace:
        other.guide(GuideObservation(o1.px, o1.py, g2[:, 0], g2[:, 1]))
        np.testing.assert_array_equal(np.stack(other.scout(o2), axis=1), a)
        if keep is not None:
            other.keep(keep)
            g2 = g2[keep]
    assert len(trace) > 10


@pytest.mark.parametrize("cfg", [BSC, BEC], ids=["bsc", "bec"])
def test_guide_half_reads_only_its_observations(cfg):
    # The same o₁ history with other received values (so a different scout state) gives the same bits.
    n = 256
    g = _treasures(cfg, 12, n)
    _, trace = _play(HCBits(), cfg, g, _normals(cfg, 12, n))
    other = HCBits()
    other.reset(n, cfg)
    rng = np.random.default_rng(5)
    for o1, m, o2, _, keep in trace:
        np.testing.assert_array_equal(other.guide(o1), m)
        noisy = o2.mhat * np.where(rng.random(o2.mhat.shape) < 0.3, -1.0, 1.0)
        other.scout(ScoutObservation(noisy, o2.px, o2.py, o2.xi))
        if keep is not None:
            other.keep(keep)
    assert len(trace) > 10


def test_a_leak_would_be_caught():
    # The scout check fails for a scout that reads the guide's state (here: the guide's treasure).
    class Leaky(HCBits):
        def scout(self, obs):
            ax, ay = super().scout(obs)
            return ax + 0.0 * self.g[:, 0] + (self.g[:, 0] % 2), ay

        def guide(self, obs):
            self.g = np.stack([obs.gx, obs.gy], axis=1)
            return super().guide(obs)

    n = 256
    g = _treasures(BSC, 11, n)
    _, trace = _play(Leaky(), BSC, g, _normals(BSC, 11, n))
    other = Leaky()
    other.reset(n, BSC)
    o1, _, o2, a, _ = trace[0]
    other.guide(GuideObservation(o1.px, o1.py, (g[:, 0] + 1) % 513, g[:, 1]))
    assert not np.array_equal(np.stack(other.scout(o2), axis=1), a)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({}, "bsc and bec channels only"),
        ({"channel": "rayleigh", "snr_db": 5.0}, "bsc and bec channels only"),
        ({"channel": "bsc", "pb": 0.5}, "pb < 0.5"),
        ({"channel": "bec", "pb": 1.0}, "pb < 1"),
    ],
)
def test_hc_bits_refusals(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        failure_probability("hc-bits", GuideScoutConfig(**kwargs), episodes=10, seed=1)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "spec, kwargs, match",
    [
        ("hc-2phase:info=decentralized,pilot=1", {}, "block rayleigh fading without CSI"),
        ("hc-2phase:info=decentralized,pilot=1", {"channel": "bsc"}, "block rayleigh fading without CSI"),
        (
            "hc-mmse:info=decentralized,pilot=2",
            {"channel": "rayleigh", "fading": "fast", "csi": False},
            "block rayleigh fading without CSI",
        ),
        (
            "hc-2phase:info=decentralized,pilot=1",
            {"channel": "rayleigh", "fading": "block"},
            "block rayleigh fading without CSI",
        ),
        (
            "hc-2phase:info=decentralized",
            {"channel": "rayleigh", "fading": "block", "csi": False},
            "fading gain",
        ),
        ("hc-2phase:pilot=1", {"channel": "rayleigh", "fading": "block", "csi": False}, "info=decentralized"),
        ("hc-2phase:info=decentralized,pilot=21", {}, "pilot must be"),
        ("hc-2phase:info=decentralized,pilot=true", {}, "pilot must be"),
    ],
)
def test_pilot_refusals(spec, kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        failure_probability(spec, GuideScoutConfig(**kwargs), episodes=10, seed=1)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("pilots", [1, 4])
def test_pilot_estimate_is_the_conditional_mean(pilots):
    # ĥ = Σ m̂/(N + σ_z²) is the MMSE estimate of h ~ CN(0, 1) from N pilots: its error e = h − ĥ has
    # mean 0, variance σ_e² = σ_z²/(N + σ_z²), and is uncorrelated with ĥ. Each is checked within five
    # standard errors of n episodes (|e|² ~ Exp(σ_e²): sd σ_e²; e·ĥ* has variance σ_e²(1 − σ_e²)).
    cfg = GuideScoutConfig(channel="rayleigh", fading="block", csi=False, snr_db=0.0)
    n = 20000
    game = GuideScoutGame.from_seed(cfg, 9, 0, n)
    policy = DecentralizedHC(True, pilot=pilots)
    policy.reset(n, cfg)
    for _ in range(pilots):
        game.transmit(policy.guide(game.guide_observation()))
        a = policy.scout(game.scout_observation())
        assert np.all(a[0] == 0) and np.all(a[1] == 0)  # the scout stays during the pilots
        realisation = game.last_realisation
        assert realisation is not None and realisation.h is not None
        h = realisation.h.copy()
        game.move(a)
    live = ~np.all(game.g == np.asarray(cfg.start), axis=1)  # an episode at the start ends at step 1
    e = (h - policy.scout_half.h_hat)[live]
    h_hat = policy.scout_half.h_hat[live]
    m = live.sum()
    var_e = cfg.noise_var / (pilots + cfg.noise_var)
    assert policy.scout_half.error_var == pytest.approx(var_e)
    se = math.sqrt(var_e / 2 / m)
    assert abs(e.real.mean()) < 5 * se and abs(e.imag.mean()) < 5 * se
    assert abs(np.mean(np.abs(e) ** 2) - var_e) < 5 * var_e / math.sqrt(m)
    cross = np.mean(e * np.conj(h_hat))
    se_cross = math.sqrt(var_e * (1 - var_e) / 2 / m)
    assert abs(cross.real) < 5 * se_cross and abs(cross.imag) < 5 * se_cross


def test_pilot_receiver_works_and_csi_bounds_it():
    cfg = GuideScoutConfig(channel="rayleigh", fading="block", csi=False, snr_db=10.0)
    pilot = failure_probability("hc-2phase:info=decentralized,pilot=4", cfg, 4096, seed=3)
    csi = failure_probability("hc-2phase:info=decentralized", cfg.replace(csi=True), 4096, seed=3)
    assert pilot.max_power <= 1.0
    assert csi.p_fail < pilot.p_fail < 0.4, (csi.p_fail, pilot.p_fail)


def test_pilot_zero_is_the_scheme_without_a_pilot():
    cfg = GuideScoutConfig(channel="rayleigh", fading="block", snr_db=5.0)
    a = run_episodes(make_policy("hc-2phase:info=decentralized"), cfg, 2, 0, 2000)
    b = run_episodes(make_policy("hc-2phase:info=decentralized,pilot=0"), cfg, 2, 0, 2000)
    assert np.array_equal(a.steps, b.steps) and np.array_equal(a.power_sum, b.power_sum)


@pytest.mark.parametrize(
    "spec, cfg",
    [
        ("hc-bits", BSC),
        ("hc-bits", BEC),
        (
            "hc-2phase:info=decentralized,pilot=2",
            GuideScoutConfig(channel="rayleigh", fading="block", csi=False),
        ),
    ],
    ids=["bsc", "bec", "pilot"],
)
def test_one_and_two_workers_agree(spec, cfg):
    one = failure_probability(spec, cfg, 4096 + 1000, seed=2, chunk_size=1024, workers=1)
    two = failure_probability(spec, cfg, 4096 + 1000, seed=2, chunk_size=1024, workers=2)
    assert (one.failures, one.mean_steps, one.mean_power) == (two.failures, two.mean_steps, two.mean_power)


def test_works_on_both_channels():
    # Far better than a scout that never leaves the start, and with every failure a timeout.
    for cfg in (BSC, BEC):
        r = failure_probability("hc-bits", cfg, 4096, seed=3)
        assert r.p_fail < 0.01 and r.mean_power == 1.0, (cfg.channel, r.p_fail)
