"""AWGN channel: statistics, power constraint, numpy and torch faces agree."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from effcomm.channel import AWGNChannel, noise_variance, project_unit_disk, validate_snr_db
from effcomm.torch_channel import AWGNChannelLayer

finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e12, max_value=1e12)


@pytest.mark.parametrize("snr_db", [-10.0, 0.0, 7.5])
def test_noise_statistics(snr_db):
    n = 200_000
    ch = AWGNChannel(snr_db)
    z = ch.sample_noise(np.random.default_rng(0), (n,))
    var = 10 ** (-snr_db / 10)
    # Each of Re/Im has variance σ²/2; the sample variance has sd ≈ σ²/2·sqrt(2/n).
    tol = 5 * (var / 2) * math.sqrt(2 / n)
    assert abs(np.var(z.real) - var / 2) < tol
    assert abs(np.var(z.imag) - var / 2) < tol
    assert abs(np.mean(np.abs(z) ** 2) - var) < 5 * var / math.sqrt(n)
    assert abs(np.mean(z.real * z.imag)) < 5 * (var / 2) / math.sqrt(n)
    assert abs(np.mean(z.real)) < 5 * math.sqrt(var / 2 / n)


def test_snr_definition():
    assert noise_variance(0.0) == 1.0
    assert noise_variance(10.0) == pytest.approx(0.1)
    assert noise_variance(-3.0) == pytest.approx(10**0.3)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -60.5, 61.0, "abc"])
def test_bad_snr(bad):
    with pytest.raises(ValueError):
        validate_snr_db(bad)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(finite, finite)
def test_projection_never_exceeds_unit_power(re, im):
    m = project_unit_disk(np.array([re + 1j * im]))
    power = m.real**2 + m.imag**2
    assert power[0] <= 1.0
    assert np.abs(m[0]) ** 2 <= 1.0
    if re * re + im * im <= 1.0:
        assert m[0] == re + 1j * im  # inside the disk: unchanged
    else:
        assert power[0] > 1.0 - 1e-12  # outside: onto the circle
        if abs(m[0]) > 0:
            assert np.angle(m[0]) == pytest.approx(np.angle(re + 1j * im), abs=1e-12)


def test_numpy_and_torch_faces_agree():
    rng = np.random.default_rng(1)
    m = (rng.normal(size=(1000, 2)) * 1.5).astype(np.float64)
    eps = rng.standard_normal((1000, 2))
    ch = AWGNChannel(-2.5)
    out_np = ch.apply(m[:, 0] + 1j * m[:, 1], ch.noise_from_normals(eps))
    layer = AWGNChannelLayer(-2.5)
    out_t = layer(torch.tensor(m), torch.tensor(eps)).numpy()
    np.testing.assert_allclose(out_t[:, 0], out_np.real, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out_t[:, 1], out_np.imag, rtol=1e-12, atol=1e-12)


def test_torch_face_is_differentiable():
    m = torch.tensor([[0.3, -0.2], [2.0, 1.0]], requires_grad=True)
    out = AWGNChannelLayer(0.0)(m, torch.zeros(2, 2))
    out.sum().backward()
    assert m.grad is not None
    np.testing.assert_allclose(m.grad[0].numpy(), [1.0, 1.0])  # inside the disk: identity
    assert torch.all(torch.isfinite(m.grad))


def test_torch_fresh_noise_statistics():
    torch.manual_seed(0)
    out = AWGNChannelLayer(0.0)(torch.zeros(100_000, 2))
    assert abs(out.var(dim=0).mean().item() - 0.5) < 5 * 0.5 * math.sqrt(2 / 100_000)
