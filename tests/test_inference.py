"""The fused inference of the R-MADDPG actors (agents.rmaddpg.inference) against torch's modules.

Tolerances: features and products bit for bit; tanh within 5.5 ulp of float64 and σ within 3·2⁻²⁴ (the
largest errors over every float32, measured in docs/results/speed-learners.md; sampled here); one network
step within 2·10⁻⁶ of torch's (outputs and memories of size ~1, after four float32 products); over whole
episodes the two paths play the same game up to last-bit differences, so their failure counts and mean
lengths agree within the sampling noise of the episodes that end differently (bounds below).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from numba import njit

from agents.loading import (
    RMADDPGBatchedPolicy,
    load_batched_policy,
    load_rmaddpg,
    resolve_device,
    split_checkpoint_spec,
)
from agents.rmaddpg.inference import (
    MIN_ROWS,
    FusedActor,
    _fma32,
    blas_sgemm,
    gru_pointwise,
    guide_features,
    matmul,
    pointwise_errors,
    scout_features,
    sigmoid32,
    tanh32,
)
from agents.rmaddpg.policies import SNR_SCALE
from effcomm.envs.config import GuideScoutConfig
from effcomm.evaluation import failure_probability

ROOT = Path(__file__).resolve().parents[1]
ZOO_MODEL = ROOT / "runs/zoo/rmaddpg/GuideScout-v0_2/final_model.zip"
NO_CONTEXT = ROOT / "runs/zoo/rmaddpg/GuideScoutNoContext-v0_1/final_model.zip"
SNR_MODEL = ROOT / "runs/zoo/rmaddpg/GuideScoutSNR-v0_1/final_model.zip"

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TANH_ULP = 5.5  # the largest error over every float32: 5.28 (docs/results/speed-learners.md)
SIGMOID_ABS = 3.0  # in units of 2⁻²⁴, likewise: 2.78


@njit(cache=False)
def _apply(x: np.ndarray, out: np.ndarray, which: int) -> None:
    for i in range(x.shape[0]):
        if which == 0:
            out[i] = sigmoid32(x[i])
        elif which == 1:
            out[i] = tanh32(x[i])
        else:  # σ written as ½ + ½·tanh(x/2)
            out[i] = np.float32(0.5) + np.float32(0.5) * tanh32(np.float32(0.5) * x[i])


def test_tanh_and_sigmoid_accuracy_on_a_lattice_of_every_float32() -> None:
    """Every 997th float32 of ±[10⁻³⁰, 40) (about 1.1 million of either sign)."""
    errors = pointwise_errors(stride=997)
    assert errors["tanh_ulp"] <= TANH_ULP
    assert errors["sigmoid_abs"] <= SIGMOID_ABS
    assert errors["sigmoid_ulp"] <= SIGMOID_ABS  # where σ ≥ ½ its ulp is 2⁻²⁴
    assert errors["tanh_ulp"] > 0.5  # it measured something (a rounded rational is not exact)


def test_tanh_and_sigmoid_on_random_arguments_and_at_the_ends() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [rng.normal(0, 4, 200_000), rng.uniform(-1e-4, 1e-4, 10_000), [0.0, 9.0, -9.0, 100.0, -100.0]]
    ).astype(np.float32)
    x64 = x.astype(np.float64)
    out = np.empty_like(x)
    _apply(x, out, 1)
    ref = np.tanh(x64)
    ulp = np.spacing(np.abs(ref).astype(np.float32)).astype(np.float64)
    assert (np.abs(out - ref) / ulp)[np.abs(ref) > 1e-30].max() <= TANH_ULP
    assert out[-2] == 1.0 and out[-1] == -1.0 and out[-5] == 0.0 and out[-4] == 1.0 and out[-3] == -1.0
    assert np.array_equal(out, -_negated(x, 1))  # odd, bit for bit
    _apply(x, out, 0)
    ref = 1.0 / (1.0 + np.exp(-x64))
    assert np.abs(out - ref).max() <= SIGMOID_ABS * 2.0**-24
    assert out[-2] == 1.0 and out[-1] == 0.0 and out[-5] == 0.5  # saturated beyond ±18.2
    assert np.all((out >= 0) & (out <= 1))


def _negated(x: np.ndarray, which: int) -> np.ndarray:
    out = np.empty_like(x)
    _apply(-x, out, which)
    return out


@njit(cache=False)
def _fmas(a: np.ndarray, b: np.ndarray, c: np.ndarray, out: np.ndarray) -> None:
    for i in range(a.shape[0]):
        out[i] = _fma32(a[i], b[i], c[i])


def test_the_fused_multiply_add_rounds_once() -> None:
    """``_fma32`` is IEEE fusedMultiplyAdd: a·b + c exact, rounded once to float32 (the kernels' bits on
    every CPU), where a product then a sum rounds twice."""
    rng = np.random.default_rng(3)
    a, b = (rng.uniform(-2, 2, 20_000).astype(np.float32) for _ in "ab")
    c = (-(a.astype(np.float64) * b) + rng.normal(0, 1e-6, a.shape)).astype(np.float32)  # cancellation
    out = np.empty_like(a)
    _fmas(a, b, c, out)
    exact = [
        Fraction(float(x)) * Fraction(float(y)) + Fraction(float(z))
        for x, y, z in zip(a, b, c, strict=True)
    ]
    expected = np.array([float(v) for v in exact], dtype=np.float64).astype(np.float32)
    # float(Fraction) rounds once to float64; the rare double rounding to float32 is told apart below
    mismatch = out != expected
    assert mismatch.mean() < 1e-3
    for i in np.flatnonzero(mismatch):  # the exact value decides
        lo, hi = sorted((out[i], expected[i]))
        assert abs(Fraction(float(out[i])) - exact[i]) <= abs(Fraction(float(expected[i])) - exact[i])
        assert np.nextafter(lo, np.float32(np.inf)) == hi
    assert not np.array_equal(out, (a * b + c).astype(np.float32))  # not a product and a sum


def test_the_blas_products_are_torchs_bit_for_bit() -> None:
    fn = blas_sgemm()
    if fn is None:
        pytest.skip("torch's library exports no usable sgemm_ here (FusedActor uses torch.mm)")
    rng = np.random.default_rng(4)
    for depth, width in ((8, 64), (5, 64), (64, 64), (64, 192), (64, 2), (9, 64)):
        w = rng.standard_normal((width, depth)).astype(np.float32)
        for rows in (1, 2, 3, 4, 5, 17, 256, 1000):
            a = rng.standard_normal((rows, depth)).astype(np.float32)
            c = np.full((rows, width), np.nan, dtype=np.float32)
            matmul(fn, a, w, c)
            expected = torch.mm(torch.from_numpy(a), torch.from_numpy(w).t()).numpy()
            assert np.array_equal(c, expected), (depth, width, rows)


def _policy(path: Path = ZOO_MODEL):  # noqa: ANN202 - an RMADDPGPolicy
    policy = load_rmaddpg(path).policy
    policy.set_training_mode(False)
    return policy


def test_features_are_bit_for_bit_torchs() -> None:
    rng = np.random.default_rng(1)
    n = 257
    p, g = rng.uniform(0, 512, (n, 2)), rng.uniform(0, 512, (n, 2))
    mhat = rng.normal(0, 1, n) + 1j * rng.normal(0, 1, n)
    xi = rng.random(n) < 0.5
    snr = rng.uniform(-10, 5, n)
    for path in (ZOO_MODEL, NO_CONTEXT):
        pol = _policy(path)
        x = np.zeros((n, 8), dtype=np.float32)
        guide_features(p[:, 0], p[:, 1], g[:, 0], g[:, 1], snr, pol.height, pol.width, pol.k, SNR_SCALE, x)
        obs = torch.from_numpy(np.concatenate([p, g], axis=1).astype(np.float32))
        assert np.array_equal(x, pol.state_features(obs).numpy())
        y = np.zeros((n, 5 if pol.context else 4), dtype=np.float32)
        scout_features(
            mhat, p[:, 0], p[:, 1], xi, snr, pol.height, pol.width, pol.context, False, SNR_SCALE, y
        )
        expected = pol.scout_features(
            torch.from_numpy(np.stack([mhat.real, mhat.imag], axis=1).astype(np.float32)),
            torch.from_numpy(p.astype(np.float32)),
            torch.from_numpy(xi.astype(np.float32)[:, None]),
        )
        assert np.array_equal(y, expected.numpy())
    x9 = np.zeros((n, 9), dtype=np.float32)  # the SNR feature, per row and as one value for every row
    guide_features(p[:, 0], p[:, 1], g[:, 0], g[:, 1], snr, 512.0, 512.0, 32.0, SNR_SCALE, x9)
    assert np.array_equal(x9[:, 8], (torch.from_numpy(snr.astype(np.float32)) / SNR_SCALE).numpy())
    guide_features(p[:, 0], p[:, 1], g[:, 0], g[:, 1], np.array([-3.0]), 512.0, 512.0, 32.0, SNR_SCALE, x9)
    assert np.all(x9[:, 8] == np.float32(-3.0) / np.float32(SNR_SCALE))


def test_gru_pointwise_matches_torchs_gru_cell() -> None:
    torch.manual_seed(0)
    cell = torch.nn.GRUCell(64, 64)
    x, h = torch.randn(300, 64), torch.randn(300, 64).clamp(-1, 1)
    with torch.no_grad():
        expected = cell(x, h).numpy()
        gi = torch.mm(x, cell.weight_ih.t()).numpy()
        gh = torch.mm(h, cell.weight_hh.t()).numpy()
    mine = h.numpy().copy()
    gru_pointwise(gi, gh, cell.bias_ih.detach().numpy(), cell.bias_hh.detach().numpy(), mine)
    assert np.abs(mine - expected).max() < 2e-6
    assert not np.array_equal(mine, h.numpy())  # it did update the memory in place


@pytest.mark.parametrize("which", ["guide_net", "scout_net"])
def test_a_fused_step_matches_the_module(which: str) -> None:
    net = getattr(_policy(), which)
    in_dim = net.mlp[0].in_features
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (100, in_dim)).astype(np.float32)
    h = rng.uniform(-1, 1, (100, 64)).astype(np.float32)
    with torch.no_grad():
        out, h_new = net(torch.from_numpy(x), torch.from_numpy(h))
    actor = FusedActor(net, capacity=16)  # grows to the rows asked for
    actor.inputs(100)[:] = x
    mine_h = h.copy()
    head = actor.step(100, mine_h)
    assert np.abs(mine_h - h_new.numpy()).max() < 2e-6
    assert np.abs(np.tanh(head) - out.numpy()).max() < 2e-6


def _step(actor: FusedActor, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    actor.inputs(x.shape[0])[:] = x
    h = h.copy()
    head = actor.step(x.shape[0], h).copy()
    return head, h


@pytest.mark.parametrize("which", ["guide_net", "scout_net"])
def test_a_rows_step_does_not_depend_on_its_call(which: str) -> None:
    """Bit for bit: any number of rows (fewer than MIN_ROWS are padded), any sub-blocks, the BLAS call or
    torch.mm, one or two torch threads (MKL alone would split calls of 5 to 11 rows between its threads),
    the rows alone or inside a larger call."""
    net = getattr(_policy(), which)
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (700, net.mlp[0].in_features)).astype(np.float32)
    h = rng.uniform(-1, 1, (700, 64)).astype(np.float32)
    head, mem = _step(FusedActor(net), x, h)
    for kwargs in ({"sub_rows": MIN_ROWS}, {"sub_rows": 100}, {"sub_rows": 4096}, {"blas": False}):
        other = _step(FusedActor(net, **kwargs), x, h)
        assert np.array_equal(other[0], head) and np.array_equal(other[1], mem), kwargs
    for threads in (1, 2):
        torch.set_num_threads(threads)  # the fixture restores the count
        for blas in (True, False):
            actor = FusedActor(net, capacity=8, blas=blas)
            for a, b in (
                (0, 1),
                (5, 7),
                (10, 13),
                (20, 24),
                (30, 35),
                (40, 47),
                (50, 61),
                (100, 357),
                (699, 700),
            ):
                part = _step(actor, x[a:b], h[a:b])
                assert np.array_equal(part[0], head[a:b]) and np.array_equal(part[1], mem[a:b]), (
                    threads,
                    a,
                    b,
                )
    with pytest.raises(ValueError, match="sub_rows"):
        FusedActor(net, sub_rows=MIN_ROWS - 1)


def _outcomes(policy: Any, config: GuideScoutConfig, episodes: int, seed: int):  # noqa: ANN202
    return failure_probability(policy, config, episodes, seed, return_outcomes=True)


@pytest.mark.parametrize("path", [ZOO_MODEL, NO_CONTEXT])
def test_the_fused_and_torch_paths_play_nearly_the_same_episodes(path: Path) -> None:
    pol = _policy(path)
    config = GuideScoutConfig(snr_db=-3.0, steps_max=45, context=pol.context)
    fused, a = _outcomes(RMADDPGBatchedPolicy(pol), config, 4096, 5)
    old, b = _outcomes(RMADDPGBatchedPolicy(pol, inference="torch"), config, 4096, 5)
    differ = a.steps != b.steps
    assert differ.mean() < 0.1  # most episodes identical to the step
    assert abs(fused.failures - old.failures) <= 3 * np.sqrt(max(1, (a.arrived != b.arrived).sum()))
    assert abs(a.steps.mean() - b.steps.mean()) < 0.1


def test_fused_blocks_and_one_call_play_the_same_episodes() -> None:
    pol = _policy()
    config = GuideScoutConfig(snr_db=-2.0, steps_max=45)
    _, a = _outcomes(RMADDPGBatchedPolicy(pol, block_rows=None), config, 3072, 11)
    _, b = _outcomes(RMADDPGBatchedPolicy(pol, block_rows=208), config, 3072, 11)
    for field in ("steps", "arrived", "power_sum", "power_max"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_one_and_two_workers_give_identical_outcomes() -> None:
    config = GuideScoutConfig(snr_db=-1.0, steps_max=45)
    spec = str(ZOO_MODEL)
    one, a = failure_probability(spec, config, 4096, 3, chunk_size=1024, return_outcomes=True)
    two, b = failure_probability(spec, config, 4096, 3, chunk_size=1024, workers=2, return_outcomes=True)
    assert one.failures == two.failures
    for field in ("steps", "arrived", "power_sum", "power_max"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_an_snr_conditioned_checkpoint_plays_alike_on_both_paths() -> None:
    pol = _policy(SNR_MODEL)
    for config in (
        GuideScoutConfig(snr_db=-4.0, steps_max=45),
        GuideScoutConfig(snr_db_range=(-10.0, 5.0), observe_snr=True, steps_max=45),
    ):
        _, a = _outcomes(RMADDPGBatchedPolicy(pol), config, 2048, 2)
        _, b = _outcomes(RMADDPGBatchedPolicy(pol, inference="torch"), config, 2048, 2)
        assert (a.steps != b.steps).mean() < 0.1 and abs(a.steps.mean() - b.steps.mean()) < 0.2


def test_checkpoint_spec_options() -> None:
    assert split_checkpoint_spec("m.zip") == ("m.zip", {})
    assert split_checkpoint_spec("d/m.zip:inference=torch,device=cpu") == (
        "d/m.zip",
        {"inference": "torch", "device": "cpu"},
    )
    with pytest.raises(ValueError, match="bad checkpoint option"):
        split_checkpoint_spec("m.zip:threads=2")
    assert load_batched_policy(f"{ZOO_MODEL}:inference=torch").inference == "torch"
    assert load_batched_policy(str(ZOO_MODEL)).inference == "fused"
    with pytest.raises(ValueError, match="inference must be one of"):
        load_batched_policy(f"{ZOO_MODEL}:inference=jit")
    with pytest.raises(ValueError, match="inference must be one of"):
        RMADDPGBatchedPolicy(_policy(), inference="jit")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: cuda is then accepted")
def test_cuda_without_a_gpu_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match="sees no CUDA GPU") as info:
        load_batched_policy(f"{ZOO_MODEL}:device=cuda")
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="unknown device"):
        resolve_device("tpu0")
    assert resolve_device(None).type == "cpu"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_plays_the_torch_path() -> None:
    policy = load_batched_policy(f"{ZOO_MODEL}:device=cuda")
    assert policy.inference == "torch" and policy.device.type == "cuda"
    config = GuideScoutConfig(snr_db=-3.0, steps_max=45)
    _, a = _outcomes(policy, config, 1024, 5)
    _, b = _outcomes(load_batched_policy(f"{ZOO_MODEL}:inference=torch"), config, 1024, 5)
    assert (a.steps != b.steps).mean() < 0.1
