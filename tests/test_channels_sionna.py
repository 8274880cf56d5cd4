"""The environment's channel statistics against Sionna's layers (``AWGN``, ``RayleighBlockFading``).

The environment owns its randomness (its episode streams); Sionna's layers draw their own. The two are
compared in distribution: the noise per real dimension given ``no`` (mean 0, variance ``no/2``), the
gain's |h|² (Exp(1): Sionna's unit-variance complex Gaussian coefficient), one gain per block for block
fading, and the received symbol of a unit-power input ``y = h·x + z``. Tolerances come from the sample
sizes (5 standard errors; two-sample Kolmogorov–Smirnov at p > 10⁻³). Skipped where Sionna is not
installed (``pip install sionna-no-rt``, Sionna 2.x, PyTorch-based).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

sionna_phy = pytest.importorskip("sionna.phy", reason="Sionna (sionna-no-rt 2.x) is not installed")
torch = pytest.importorskip("torch")

from scipy import stats  # noqa: E402

from effcomm.envs import GuideScoutConfig, GuideScoutGame  # noqa: E402
from effcomm.envs.streams import BLOCK  # noqa: E402

N = 2 * BLOCK  # episodes of the environment's sample (and as many Sionna draws)
STEPS = 4


def _env_draws(cfg: GuideScoutConfig, seed: int = 3) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """``(z, h, m̂)`` ``(STEPS, N)`` of the batched game (the evaluator's streams) sending x = 1."""
    game = GuideScoutGame.from_seed(cfg, seed, 0, N, compute_reward=False)
    zs, hs, ys = [], [], []
    for _ in range(STEPS):
        y = game.transmit(np.full(N, 1.0 + 0.0j))
        r = game.last_realisation
        zs.append(r.z.copy())
        hs.append(None if r.h is None else r.h.copy())
        ys.append(y.copy())
        game.move(np.zeros((N, 2)))  # rows are never dropped: every row draws every step
    return np.array(zs), (None if hs[0] is None else np.array(hs)), np.array(ys)


def _sionna():
    from sionna.phy import config
    from sionna.phy.channel import AWGN, RayleighBlockFading

    config.seed = 7
    return AWGN(precision="double"), RayleighBlockFading(1, 1, 1, 1, precision="double")


def _same_distribution(a: np.ndarray, b: np.ndarray) -> None:
    assert stats.ks_2samp(a, b).pvalue > 1e-3


@pytest.mark.parametrize("snr_db", [-5.0, 0.0, 10.0])
def test_awgn_noise_matches_sionnas_awgn(snr_db):
    awgn, _ = _sionna()
    cfg = GuideScoutConfig(snr_db=snr_db)
    z, _, _ = _env_draws(cfg)
    no = cfg.noise_var  # Sionna's `no`: the noise variance per complex dimension
    zs = awgn(torch.zeros(STEPS, N, dtype=torch.complex128), no).numpy()
    for sample in (z, zs):
        for part in (sample.real.ravel(), sample.imag.ravel()):
            n = part.size
            assert abs(part.mean()) < 5 * math.sqrt(no / 2 / n)
            assert abs(part.var() - no / 2) < 5 * (no / 2) * math.sqrt(2 / n)
    _same_distribution(z.real.ravel(), zs.real.ravel())
    _same_distribution(z.imag.ravel(), zs.imag.ravel())


@pytest.mark.parametrize("fading", ["fast", "block"])
def test_rayleigh_gain_and_output_match_sionna(fading):
    awgn, rayleigh = _sionna()
    cfg = GuideScoutConfig(snr_db=3.0, channel="rayleigh", fading=fading)
    _, h, y = _env_draws(cfg)
    assert h is not None
    # Sionna's block fading: one coefficient per batch example, tiled over the time steps.
    a, _ = rayleigh(batch_size=N, num_time_steps=STEPS)
    hs = a[:, 0, 0, 0, 0, 0, :].numpy().T  # (STEPS, N)
    np.testing.assert_array_equal(hs[0], hs[-1])
    if fading == "block":
        np.testing.assert_array_equal(h[0], h[-1])
        env_gain, sionna_gain = np.abs(h[0]) ** 2, np.abs(hs[0]) ** 2
    else:
        assert not np.array_equal(h[0], h[1])
        # fast fading is a fresh block each step: Sionna's draws of STEPS independent batches
        hs = np.stack(
            [rayleigh(batch_size=N, num_time_steps=1)[0][:, 0, 0, 0, 0, 0, 0].numpy() for _ in range(STEPS)]
        )
        env_gain, sionna_gain = (np.abs(h) ** 2).ravel(), (np.abs(hs) ** 2).ravel()
    for g2 in (env_gain, sionna_gain):
        assert abs(g2.mean() - 1.0) < 5 / math.sqrt(g2.size)  # Exp(1): mean 1, sd 1
        assert stats.kstest(g2, "expon").pvalue > 1e-3
    _same_distribution(env_gain, sionna_gain)
    # The received unit-power symbol: y = h·x + z against Sionna's AWGN(h·x, no), on the first step
    # (independent rows in both).
    ys = awgn(torch.from_numpy(hs[0]) * torch.ones(N, dtype=torch.complex128), cfg.noise_var).numpy()
    _same_distribution(np.abs(y[0]) ** 2, np.abs(ys) ** 2)


@pytest.mark.parametrize("name", ["bsc", "bec"])
def test_binary_channels_match_sionnas(name):
    """Flip / erasure rates and outputs of a bipolar input against Sionna's ``BinarySymmetricChannel`` and
    ``BinaryErasureChannel`` (``bipolar_input=True``: an erasure is 0, as here)."""
    from sionna.phy import config
    from sionna.phy.channel import BinaryErasureChannel, BinarySymmetricChannel

    config.seed = 11
    bits, pb = 8, 0.15
    cfg = GuideScoutConfig(channel=name, bits=bits, pb=pb)
    game = GuideScoutGame.from_seed(cfg, 5, 0, N, compute_reward=False)
    x = np.where(np.arange(bits) % 2 == 0, 1.0, -1.0)[None, :].repeat(N, axis=0)
    y = game.transmit(x)
    layer = (BinarySymmetricChannel if name == "bsc" else BinaryErasureChannel)(
        bipolar_input=True, precision="double"
    )
    ys = layer(torch.from_numpy(x), pb).numpy()
    changed, changed_s = (y != x).ravel(), (ys != x).ravel()
    n = changed.size
    for rate in (changed.mean(), changed_s.mean()):
        assert abs(rate - pb) < 5 * math.sqrt(pb * (1 - pb) / n)
    # every output is a bipolar sign (BSC) or a sign or 0 (BEC) in both
    allowed = {-1.0, 1.0} if name == "bsc" else {-1.0, 0.0, 1.0}
    assert set(np.unique(y)) <= allowed and set(np.unique(ys)) <= allowed
    np.testing.assert_array_equal(y[~(y != x)], x[~(y != x)])
