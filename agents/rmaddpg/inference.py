"""Fused inference of the R-MADDPG actors for evaluation: one compiled call an actor step, no per-step
allocation, the GRU's pointwise part in one pass.

An actor step (:class:`~agents.rmaddpg.policies.RecurrentNet`) is ``Linear → LReLU → Linear → LReLU →
GRUCell → Linear → tanh``. Through torch's modules every product, bias, activation and each of the GRU
cell's pointwise operations is a call from Python and a pass over the rows with a fresh array; together
they cost about as long as the matrix products (``docs/results/speed-learners.md``). :class:`FusedActor`
runs the whole step in one compiled call (:func:`actor_forward`), over sub-blocks of rows small enough for
the core's cache:

* the matrix products by the same BLAS routine torch's ``nn.Linear`` and ``nn.GRUCell`` reach,
  ``sgemm_`` of torch's own library (MKL on x86-64), called from the compiled code with the arguments
  that reproduce ``torch.mm`` bit for bit (checked on a probe once a process, :func:`blas_sgemm`; where
  the routine is missing or disagrees, ``torch.mm`` is called instead, block by block, with the same
  results);
* each bias added and each leaky ReLU applied in one pass over its layer's output (``addmm``'s bias is
  added after the product, so the sum is the same float32 as torch's);
* the GRU's pointwise part (biases, two sigmoids, a product, a tanh, the memory update) one pass a row
  (:func:`gru_pointwise`), writing the new memory over the old one;
* the observation features (:func:`guide_features`, :func:`scout_features`, bit for bit those of
  :meth:`~agents.rmaddpg.policies.RMADDPGPolicy.state_features` and ``scout_features``) and the head's
  tanh and mapping into the unit disk (:func:`guide_head`, :func:`scout_head`) compiled too, reading and
  writing the game's float64 arrays directly.

The fused path is written for the AWGN channel's actors: a guide with two outputs mapped into the unit
disk, a scout reading (Re m̂, Im m̂, p, ξ[, SNR]). A policy trained on another channel (Rayleigh, whose scout
may read the gain h; the binary channels, whose guide sends ``bits`` reals and whose scout reads ``bits``
received values) plays through torch's modules instead: :class:`agents.loading.RMADDPGBatchedPolicy` picks
``inference=torch`` for it and refuses ``inference=fused`` in one line.

A row's products do not depend on the other rows of its call when the call has at least
:data:`MIN_ROWS` rows and MKL runs it on one thread (MKL takes other kernels for one to three rows, and
with several threads it splits calls of 5 to 11 rows into such pieces): sub-blocks never have fewer, a
call with fewer rows is computed on rows padded to that many, and the step sets MKL's threads to one for
its calling thread (``MKL_Set_Num_Threads_Local``, restored after), so an episode plays alike whatever the
blocks, chunks, number of running episodes around it or torch threads.

tanh (:func:`tanh32`) is a rational function ``x·P(t)/Q(t)`` of ``t = min(x², 9.1²)``, P and Q of degree 4
(the coefficients below, fitted here), evaluated by Estrin's scheme with fused multiply-adds and clamped
to ±1: 14 IEEE float32 operations, one division, no exponential; σ (:func:`sigmoid32`) is
``½ + ½·tanh(x/2)``, computed with the coefficients scaled by powers of two and its last step one fused
multiply-add. The fused multiply-adds are explicit (``llvm.fma``, one rounding, :func:`_fma32`) and the
kernels are otherwise compiled without fast-math (no reassociation, no contraction, no library calls), so
the pointwise results are the same bits on any x86-64 CPU whatever its vector width. tanh is within 5.3
ulp of the exact value and σ within 2.8·2⁻²⁴ (:func:`pointwise_errors`, over every float32 in
``docs/results/speed-learners.md``, sampled in ``tests/test_inference.py``), where torch's are within 1
and 2 ulp: single steps agree with torch's modules to about 10⁻⁶, and some episodes end a step earlier or
later (measured in the results log). The matrix products are torch's, and their kernels depend on the CPU
(``MKL_CBWR`` fixes them; the results log gives the spread).
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from torch import nn

if TYPE_CHECKING:
    from agents.rmaddpg.policies import RecurrentNet

__all__ = [
    "MIN_ROWS",
    "SIGMOID_CLAMP",
    "SUB_ROWS",
    "TANH_CLAMP",
    "FusedActor",
    "actor_forward",
    "blas_sgemm",
    "compact_rows",
    "gru_pointwise",
    "guide_features",
    "guide_head",
    "matmul",
    "pointwise_errors",
    "scout_features",
    "scout_head",
    "sigmoid32",
    "tanh32",
]

#: Rows a product call needs at least for its rows' results not to depend on the call (MKL computes one
#: to three rows by other kernels; measured with the products of the zoo's actors).
MIN_ROWS = 4
#: Rows per sub-block of :func:`actor_forward`: its hidden layers, gates and memories (about 0.4 MB at
#: 256 rows and a GRU of 64) stay in a core's L2 cache between the products and the pointwise passes.
SUB_ROWS = 256

# tanh(y) ≈ y·P(y²)/Q(y²) on |y| ≤ 9.1: P, Q of degree 4, Q(0) = 1, fitted for the least largest relative
# error (Lawson's iteratively reweighted least squares on the linearised problem, 4000 Chebyshev nodes and
# 200 near 0), rounded to float32. The literals are those float32 values (and σ's coefficients below
# their exact scalings), so every machine uses the same bits. Relative error of the exact rational:
# 2.3·10⁻⁸. Rounded, it overshoots 1 by an ulp here and there above 8, and reaches 1 by 9.1: the result
# is clamped to ±1.
_P0 = np.float32(1.0)
_P1 = np.float32(0.13374461233615875)
_P2 = np.float32(0.003487794427201152)
_P3 = np.float32(2.0480918465182185e-05)
_P4 = np.float32(1.3177169577716086e-08)
_Q0 = np.float32(1.0)
_Q1 = np.float32(0.46707776188850403)
_Q2 = np.float32(0.02584732510149479)
_Q3 = np.float32(0.0003272893081884831)
_Q4 = np.float32(7.703897608735133e-07)
#: |argument| bound of :func:`tanh32` (beyond 9.02 tanh rounds to ±1 in float32, and the rational
#: rounds to at least 1 at 9.1).
TANH_CLAMP = np.float32(9.1)
_HALF = np.float32(0.5)
# σ(x) = ½ + ½·tanh(x/2) = ½ + x·P(x²/4)/(4·Q(x²/4)), |x| ≤ 18.2: the same rational with its
# coefficients scaled by powers of two (c_k/4^(k+1) for P, c_k/4^k for Q), exact in float32, so P and Q
# round as tanh32's at x/2 scaled by a power of two, two multiplications fewer; the last step
# ½ + x·(P/Q) is one fused multiply-add. Divisions of float32 by powers of two, hence exact: the same
# bits on every machine.
_S0, _S1, _S2, _S3, _S4 = (c / np.float32(4.0 ** (k + 1)) for k, c in enumerate((_P0, _P1, _P2, _P3, _P4)))
_R0, _R1, _R2, _R3, _R4 = (c / np.float32(4.0**k) for k, c in enumerate((_Q0, _Q1, _Q2, _Q3, _Q4)))
#: |argument| bound of :func:`sigmoid32` (2 × :data:`TANH_CLAMP`).
SIGMOID_CLAMP = TANH_CLAMP * np.float32(2.0)
# The clamps act on x²: fl(x·x) ≤ fl(c·c) exactly when |x| ≤ c, so within the bound every operation is
# that of clamping x, one operation fewer.
_TANH_CLAMP2 = TANH_CLAMP * TANH_CLAMP
_SIGMOID_CLAMP2 = SIGMOID_CLAMP * SIGMOID_CLAMP


if TYPE_CHECKING:  # what the compiled code sees (numba types the intrinsic below)

    def _fma32(a: np.float32, b: np.float32, c: np.float32) -> np.float32: ...

else:

    @intrinsic
    def _fma32(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        """``a·b + c`` in float32 with one rounding (IEEE fusedMultiplyAdd, LLVM's ``llvm.fma.f32``): an FMA
        instruction where the CPU has one (every x86-64 CPU with AVX2), else the C library's correctly rounded
        ``fmaf``, so the same bits everywhere, vectorised or not."""
        sig = types.float32(types.float32, types.float32, types.float32)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            flt = ir.FloatType()
            fma = builder.module.declare_intrinsic("llvm.fma", [flt], ir.FunctionType(flt, [flt, flt, flt]))
            return builder.call(fma, args)

        return sig, codegen


@njit(cache=True, error_model="numpy", inline="always")
def _quartic(t: np.float32, t2: np.float32, c0: Any, c1: Any, c2: Any, c3: Any, c4: Any) -> np.float32:
    """``c₀ + c₁t + c₂t² + c₃t³ + c₄t⁴`` by Estrin's scheme in fused multiply-adds,
    ``fma(t², fma(c₄, t², fma(c₃, t, c₂)), fma(c₁, t, c₀))`` (``t2`` = ``t·t``): four roundings."""
    return _fma32(t2, _fma32(c4, t2, _fma32(c3, t, c2)), _fma32(c1, t, c0))


@njit(cache=True, error_model="numpy", inline="always")
def tanh32(x: np.float32) -> np.float32:
    """tanh(x) in float32: ``t = min(x², 9.1²)``, ``clamp(x·P(t)/Q(t), ±1)`` with P and Q by
    :func:`_quartic`: a fixed sequence of IEEE operations, within 5.3 ulp, odd, exactly ±1 beyond ±9.1
    (there ``x·P/Q`` is ``x/9.1`` times the rational's value at 9.1, at least 1)."""
    one = np.float32(1.0)
    t = min(x * x, _TANH_CLAMP2)
    t2 = t * t
    p = _quartic(t, t2, _P0, _P1, _P2, _P3, _P4)
    q = _quartic(t, t2, _Q0, _Q1, _Q2, _Q3, _Q4)
    return min(max(x * p / q, -one), one)


@njit(cache=True, error_model="numpy", inline="always")
def sigmoid32(x: np.float32) -> np.float32:
    """σ(x) = ½ + ½·tanh(x/2) in float32, ``clamp(fma(x, P/Q, ½), [0, 1])`` with :func:`tanh32`'s P and Q
    at x²/4 (their coefficients scaled by powers of two): within 2.8·2⁻²⁴ absolute, so 2.8 ulp where
    σ ≥ ½; exactly 0 and 1 beyond ±18.2."""
    t = min(x * x, _SIGMOID_CLAMP2)
    t2 = t * t
    p = _quartic(t, t2, _S0, _S1, _S2, _S3, _S4)
    q = _quartic(t, t2, _R0, _R1, _R2, _R3, _R4)
    return min(max(_fma32(x, p / q, _HALF), np.float32(0.0)), np.float32(1.0))


@njit(cache=True, error_model="numpy")
def _errors(lo: int, hi: int, stride: int) -> tuple[float, float, float]:
    """:func:`pointwise_errors` over the float32 bit patterns ``lo, lo + stride, … < hi`` (positive floats)
    and their negatives."""
    one = np.ones(1, dtype=np.int32)
    bits = one.view(np.float32)
    tanh_ulp = sig_ulp = sig_abs = 0.0
    for b in range(lo, hi, stride):
        one[0] = b
        for x in (bits[0], -bits[0]):
            x64 = np.float64(x)
            ref = np.tanh(x64)
            err = abs(np.float64(tanh32(x)) - ref)
            tanh_ulp = max(tanh_ulp, err / np.float64(np.spacing(np.float32(abs(ref)))))
            ref = 1.0 / (1.0 + np.exp(-x64))
            err = abs(np.float64(sigmoid32(x)) - ref)
            sig_abs = max(sig_abs, err * 2.0**24)
            if ref >= 0.5:
                sig_ulp = max(sig_ulp, err / np.float64(np.spacing(np.float32(ref))))
    return tanh_ulp, sig_ulp, sig_abs


def pointwise_errors(stride: int = 1, lo: float = 1e-30, hi: float = 40.0) -> dict[str, float]:
    """The largest errors of :func:`tanh32` and :func:`sigmoid32` against float64 over every ``stride``-th
    float32 of ±[lo, hi) (``stride=1``: all of them; beyond 40 both are exactly saturated, below 10⁻³⁰
    tanh(x) = x and σ(x) = ½ in float32): ``tanh_ulp`` (in ulp of the exact value), ``sigmoid_ulp`` (ulp,
    where σ ≥ ½) and ``sigmoid_abs`` (absolute, in units of 2⁻²⁴, everywhere).

    :param stride: step between the float32 bit patterns tried. :param lo: smallest |x|. :param hi: bound.
    """
    lo_bits = int(np.array([lo], dtype=np.float32).view(np.int32)[0])
    hi_bits = int(np.array([hi], dtype=np.float32).view(np.int32)[0])
    tanh_ulp, sig_ulp, sig_abs = _errors(lo_bits, hi_bits, int(stride))
    return {"tanh_ulp": tanh_ulp, "sigmoid_ulp": sig_ulp, "sigmoid_abs": sig_abs}


@intrinsic
def _call_sgemm(
    typingctx: Any,
    fn: Any,
    transa: Any,
    transb: Any,
    m: Any,
    n: Any,
    k: Any,
    alpha: Any,
    a: Any,
    lda: Any,
    b: Any,
    ldb: Any,
    beta: Any,
    c: Any,
    ldc: Any,
) -> Any:
    """Call the BLAS routine ``sgemm_`` at address ``fn`` with the 13 pointers given as integers (the
    Fortran interface: every argument by reference)."""
    sig = types.void(fn, transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr] * 13)
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(callee, [builder.inttoptr(v, ptr) for v in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always")
def _scratch() -> np.ndarray:
    """The by-reference arguments of ``sgemm_``: 40 bytes, ``'T'``, ``'N'``, six int32 (m, n, k, lda, ldb,
    ldc from byte 8), α = 1 and β = 0 (float32, bytes 32 and 36)."""
    raw = np.zeros(40, dtype=np.uint8)
    raw[0] = 84  # 'T'
    raw[1] = 78  # 'N'
    raw.view(np.float32)[8] = 1.0
    return raw


@njit(cache=True, inline="always")
def _mm(fn: int, raw: np.ndarray, a: np.ndarray, rows: int, w: np.ndarray, c: np.ndarray) -> None:
    """``c[:rows] = a[:rows] @ wᵀ`` by ``sgemm_`` (``a`` ``(≥rows, K)``, ``w`` ``(N, K)``, ``c``
    ``(≥rows, N)``, all C-contiguous float32): column-major ``cᵀ = w · aᵀ``, i.e. ``('T', 'N', N, rows, K,
    1, w, K, a, K, 0, c, N)``, the call that reproduces ``torch.mm(a, w.t())``."""
    dims = raw.view(np.int32)
    width, depth = w.shape[0], w.shape[1]
    dims[2] = width
    dims[3] = rows
    dims[4] = depth
    dims[5] = depth
    dims[6] = depth
    dims[7] = width
    p = raw.ctypes.data
    _call_sgemm(  # type: ignore[call-arg]  # numba intrinsic
        fn, p, p + 1, p + 8, p + 12, p + 16, p + 32, w.ctypes.data, p + 20, a.ctypes.data, p + 24, p + 36,
        c.ctypes.data, p + 28,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def matmul(fn: int, a: np.ndarray, w: np.ndarray, c: np.ndarray) -> None:
    """``c = a @ wᵀ`` by the BLAS routine at ``fn`` (:func:`blas_sgemm`): ``a`` ``(n, K)``, ``w`` ``(N, K)``,
    ``c`` ``(n, N)``, C-contiguous float32."""
    _mm(fn, _scratch(), a, a.shape[0], w, c)


@njit(cache=True, error_model="numpy", inline="always")
def _bias_leaky_relu(y: np.ndarray, rows: int, b: np.ndarray, slope: np.float32) -> None:
    """``y[:rows] ← LReLU(y + b)`` in place, in float32 as ``addmm`` then ``leaky_relu``
    (``v > 0 ? v : v·s``)."""
    for i in range(rows):
        for j in range(y.shape[1]):
            v = y[i, j] + b[j]
            y[i, j] = v if v > 0 else v * slope


@njit(cache=True, error_model="numpy", inline="always")
def _gru_rows(
    gi: np.ndarray, gh: np.ndarray, b_ih: np.ndarray, b_hh: np.ndarray, h: np.ndarray, rows: int
) -> None:
    """:func:`gru_pointwise` on the first ``rows`` rows."""
    width = h.shape[1]
    for i in range(rows):  # 2-d indexing: no row views (no reference counting a row)
        for j in range(width):
            r = sigmoid32((gh[i, j] + b_hh[j]) + (gi[i, j] + b_ih[j]))
            k = width + j
            z = sigmoid32((gh[i, k] + b_hh[k]) + (gi[i, k] + b_ih[k]))
            k += width
            c = tanh32(_fma32(gh[i, k] + b_hh[k], r, gi[i, k] + b_ih[k]))
            h[i, j] = _fma32(h[i, j] - c, z, c)


@njit(cache=True, error_model="numpy")
def gru_pointwise(gi: np.ndarray, gh: np.ndarray, b_ih: np.ndarray, b_hh: np.ndarray, h: np.ndarray) -> None:
    """The GRU cell's pointwise part, one pass a row: ``h`` is overwritten by the new memory (torch's gate
    order r, z, n; ``i = x·W_ihᵀ + b_ih``, ``g = h·W_hhᵀ + b_hh``) ``r = σ(g_r + i_r)``, ``z = σ(g_z + i_z)``,
    ``n = tanh(i_n + r·g_n)``, ``h' = (h − n)·z + n``, in float32 as torch's ``gru_cell`` but for σ and
    tanh (:func:`sigmoid32`, :func:`tanh32`) and the two products-and-sums ``r·g_n + i_n`` and
    ``(h − n)·z + n``, each one fused multiply-add (one rounding where torch rounds twice).

    :param gi: ``(n, 3H)`` float32, ``x·W_ihᵀ`` (the bias not yet added). :param gh: ``(n, 3H)`` float32,
        ``h·W_hhᵀ``. :param b_ih: ``(3H,)``. :param b_hh: ``(3H,)``. :param h: ``(n, H)`` float32 memory,
        updated in place.
    """
    _gru_rows(gi, gh, b_ih, b_hh, h, h.shape[0])


@njit(cache=True, error_model="numpy")
def compact_rows(h: np.ndarray, keep: np.ndarray) -> int:
    """Move the rows of ``h`` whose ``keep`` is True to its front, in order, in place (no new array: the
    memories of the episodes still running, after some ended); returns how many there are.

    :param h: ``(n, H)`` C-contiguous memories. :param keep: ``(n,)`` bool.
    """
    out = 0
    for i in range(h.shape[0]):
        if keep[i]:
            if out != i:
                for j in range(h.shape[1]):
                    h[out, j] = h[i, j]
            out += 1
    return out


@njit(cache=True, error_model="numpy")
def _add_bias(o: np.ndarray, b: np.ndarray) -> None:
    for i in range(o.shape[0]):
        for j in range(o.shape[1]):
            o[i, j] = o[i, j] + b[j]


@njit(cache=True, error_model="numpy")
def _bias_leaky_relu_all(y: np.ndarray, b: np.ndarray, slope: np.float32) -> None:
    _bias_leaky_relu(y, y.shape[0], b, slope)


@njit(cache=True, error_model="numpy")
def actor_forward(
    fn: int,
    x: np.ndarray,
    h: np.ndarray,
    weights: tuple[np.ndarray, ...],
    biases: tuple[np.ndarray, ...],
    slopes: np.ndarray,
    w_ih: np.ndarray,
    b_ih: np.ndarray,
    w_hh: np.ndarray,
    b_hh: np.ndarray,
    w_out: np.ndarray,
    b_out: np.ndarray,
    hidden: tuple[np.ndarray, ...],
    gi: np.ndarray,
    gh: np.ndarray,
    out: np.ndarray,
    sub: int,
) -> None:
    """One actor step over the rows of ``x`` (at least :data:`MIN_ROWS`), ``sub`` rows at a time (a last
    part of fewer than :data:`MIN_ROWS` rows joins the one before): ``Linear → LReLU`` blocks, the GRU's
    two products and pointwise part (the memory ``h`` updated in place), the head's product and bias into
    ``out``. Products by ``sgemm_`` at ``fn`` (:func:`blas_sgemm`).

    :param x: ``(n, in)`` inputs. :param h: ``(n, H)`` memories. :param weights: the hidden layers'
        ``(out, in)`` weights (as stored by ``nn.Linear``). :param biases: their biases. :param slopes: their
        leaky ReLUs' negative slopes (float32). :param w_ih: ``(3H, in)``, likewise ``b_ih``, ``w_hh``,
        ``b_hh`` (``nn.GRUCell``'s), ``w_out``, ``b_out`` (the head's). :param hidden: one buffer a hidden
        layer, ``(sub + MIN_ROWS − 1, out)``. :param gi: ``(sub + MIN_ROWS − 1, 3H)`` buffer, likewise
        ``gh``. :param out: ``(n, head)`` head outputs before the tanh. :param sub: rows per sub-block.
    """
    raw = _scratch()
    rows = x.shape[0]
    start = 0
    while start < rows:
        stop = min(start + sub, rows)
        if rows - stop < MIN_ROWS:
            stop = rows
        n = stop - start
        a = x[start:stop]
        for layer in range(len(weights)):
            y = hidden[layer]
            _mm(fn, raw, a, n, weights[layer], y)
            _bias_leaky_relu(y, n, biases[layer], slopes[layer])
            a = y
        hb = h[start:stop]
        _mm(fn, raw, a, n, w_ih, gi)
        _mm(fn, raw, hb, n, w_hh, gh)
        _gru_rows(gi, gh, b_ih, b_hh, hb, n)
        o = out[start:stop]
        _mm(fn, raw, hb, n, w_out, o)
        for i in range(n):
            for j in range(o.shape[1]):
                o[i, j] = o[i, j] + b_out[j]
        start = stop


def _torch_library() -> Path | None:
    """torch's library holding its BLAS (``libtorch_cpu``), if found."""
    folder = Path(torch.__file__).resolve().parent / "lib"
    for name in ("libtorch_cpu.so", "libtorch_cpu.dylib", "torch_cpu.dll"):
        if (folder / name).is_file():
            return folder / name
    return None


@functools.cache
def _mkl_local_threads() -> Any:
    """MKL's ``MKL_Set_Num_Threads_Local`` in torch's library (sets the calling thread's MKL threads and
    returns the previous setting, 0 meaning MKL's global one), or ``None`` (another BLAS)."""
    path = _torch_library()
    try:
        fn = ctypes.CDLL(str(path)).MKL_Set_Num_Threads_Local if path is not None else None
    except (OSError, AttributeError):
        return None
    if fn is not None:
        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
    return fn


@functools.cache
def blas_sgemm() -> int | None:
    """The address of ``sgemm_`` in torch's own library, the routine ``torch.mm`` calls for float32 on the
    CPU, where calling it as :func:`matmul` does gives ``torch.mm``'s results bit for bit on a probe
    (products of 1 to 9 rows and of 300, depths 5 to 64); ``None`` otherwise (then :class:`FusedActor`
    calls ``torch.mm``)."""
    path = _torch_library()
    if path is None:
        return None
    try:
        fn = ctypes.cast(ctypes.CDLL(str(path)).sgemm_, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return None
    if not fn:
        return None
    rng = np.random.default_rng(0)
    for rows, depth, width in ((1, 5, 64), (3, 8, 64), (4, 64, 192), (9, 64, 2), (300, 64, 64)):
        a = rng.standard_normal((rows, depth)).astype(np.float32)
        w = rng.standard_normal((width, depth)).astype(np.float32)
        c = np.empty((rows, width), dtype=np.float32)
        matmul(fn, a, w, c)
        with torch.inference_mode():
            expected = torch.mm(torch.from_numpy(a), torch.from_numpy(w).t()).numpy()
        if not np.array_equal(c, expected):
            return None
    return int(fn)


@njit(cache=True, error_model="numpy", inline="always")
def _guide_row(
    px: float,
    py: float,
    gx: float,
    gy: float,
    snr_db: float,
    height: float,
    width: float,
    k: float,
    snr_scale: float,
    f: np.ndarray,
) -> None:
    """One row of :func:`guide_features` into ``f`` (8 or 9 float32)."""
    hh, ww, kk = np.float32(height), np.float32(width), np.float32(k)
    two, one = np.float32(2.0), np.float32(1.0)
    x0, y0 = np.float32(px), np.float32(py)
    x1, y1 = np.float32(gx), np.float32(gy)
    dx, dy = x1 - x0, y1 - y0
    f[0] = two * x0 / hh - one
    f[1] = two * y0 / ww - one
    f[2] = two * x1 / hh - one
    f[3] = two * y1 / ww - one
    f[4] = dx / hh
    f[5] = dy / ww
    f[6] = min(max(dx / kk, -one), one)
    f[7] = min(max(dy / kk, -one), one)
    if f.shape[0] > 8:
        f[8] = np.float32(snr_db) / np.float32(snr_scale)


@njit(cache=True, error_model="numpy", inline="always")
def _scout_row(
    mhat: complex,
    px: float,
    py: float,
    xi: bool,
    snr_db: float,
    height: float,
    width: float,
    context: bool,
    with_snr: bool,
    snr_scale: float,
    f: np.ndarray,
) -> None:
    """One row of :func:`scout_features` into ``f`` (4 to 6 float32)."""
    two, one = np.float32(2.0), np.float32(1.0)
    f[0] = np.float32(mhat.real)
    f[1] = np.float32(mhat.imag)
    f[2] = two * np.float32(px) / np.float32(height) - one
    f[3] = two * np.float32(py) / np.float32(width) - one
    col = 4
    if context:
        f[col] = np.float32(1.0) if xi else np.float32(0.0)
        col += 1
    if with_snr:
        f[col] = np.float32(snr_db) / np.float32(snr_scale)


@njit(cache=True, error_model="numpy")
def guide_features(
    px: np.ndarray,
    py: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    snr_db: np.ndarray,
    height: float,
    width: float,
    k: float,
    snr_scale: float,
    out: np.ndarray,
) -> None:
    """o₁ = (p, g) → the guide's input row by row, in float32 as ``state_features`` (then the SNR feature
    ``snr_db/snr_scale`` when ``out`` has a 9th column): ``2p/world − 1``, ``2g/world − 1``,
    ``(g − p)/world``, ``clip((g − p)/k, ±1)``.

    :param px: ``(n,)`` float64 (likewise ``py``, ``gx``, ``gy``). :param snr_db: ``(n,)`` or ``(1,)``
        (one SNR for every row); unused without the 9th column. :param out: ``(n, 8 or 9)`` float32.
    """
    last = snr_db.shape[0] - 1
    for i in range(out.shape[0]):
        _guide_row(px[i], py[i], gx[i], gy[i], snr_db[min(i, last)], height, width, k, snr_scale, out[i])


@njit(cache=True, error_model="numpy")
def scout_features(
    mhat: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    xi: np.ndarray,
    snr_db: np.ndarray,
    height: float,
    width: float,
    context: bool,
    with_snr: bool,
    snr_scale: float,
    out: np.ndarray,
) -> None:
    """o₂ = (m̂, p, ξ) → the scout's input as ``scout_features`` (Re m̂, Im m̂, ``2p/world − 1``, ξ when
    ``context``, then the SNR feature when ``with_snr``), in float32.

    :param mhat: ``(n,)`` complex128. :param px: ``(n,)`` float64 (likewise ``py``). :param xi: ``(n,)``
        bool. :param snr_db: ``(n,)`` or ``(1,)``. :param out: ``(n, 4 … 6)`` float32.
    """
    last = snr_db.shape[0] - 1
    for i in range(out.shape[0]):
        _scout_row(
            mhat[i],
            px[i],
            py[i],
            xi[i],
            snr_db[min(i, last)],
            height,
            width,
            context,
            with_snr,
            snr_scale,
            out[i],
        )


@njit(cache=True, error_model="numpy")
def guide_head(o: np.ndarray, m: np.ndarray) -> None:
    """The guide's head output ``(n, 2)`` → tanh → the unit disk (``square_to_disk`` in float32) → the
    complex messages ``m`` ``(n,)`` complex128."""
    one, half = np.float32(1.0), np.float32(0.5)
    for i in range(o.shape[0]):
        x, y = tanh32(o[i, 0]), tanh32(o[i, 1])
        re = x * np.sqrt(one - half * y * y)
        im = y * np.sqrt(one - half * x * x)
        m[i] = complex(np.float64(re), np.float64(im))


@njit(cache=True, error_model="numpy")
def scout_head(o: np.ndarray, k: float, a: np.ndarray) -> None:
    """The scout's head output ``(n, 2)`` → tanh → the step ``k·tanh`` in world units, ``a`` ``(n, 2)``
    float64."""
    for i in range(o.shape[0]):
        a[i, 0] = k * np.float64(tanh32(o[i, 0]))
        a[i, 1] = k * np.float64(tanh32(o[i, 1]))


class FusedActor:
    """One actor (:class:`~agents.rmaddpg.policies.RecurrentNet`) for inference on the CPU: a step is one
    call of :func:`actor_forward` (products by torch's ``sgemm_``, biases, leaky ReLUs and the GRU's
    pointwise part fused), over sub-blocks of ``sub_rows`` rows; where :func:`blas_sgemm` finds no usable
    routine (or ``blas=False``), the same step with ``torch.mm`` for the products, sub-block by sub-block.
    The input and output buffers are allocated for ``capacity`` rows (and again only when a call needs
    more), the hidden buffers once for a sub-block.

    :param net: the trained network (its weights are read in place: views of the parameters).
    :param capacity: rows of the input and output buffers to start with.
    :param sub_rows: rows per sub-block (default :data:`SUB_ROWS`; at least :data:`MIN_ROWS`).
    :param blas: call ``sgemm_`` from the compiled step (default) or ``torch.mm`` (``False``).
    """

    def __init__(
        self, net: RecurrentNet, capacity: int = 0, sub_rows: int = SUB_ROWS, blas: bool = True
    ) -> None:
        linears = [m for m in net.mlp if isinstance(m, nn.Linear)]
        slopes = [m.negative_slope for m in net.mlp if isinstance(m, nn.LeakyReLU)]
        if not linears or len(slopes) != len(linears) or not isinstance(net.gru, nn.GRUCell):
            raise ValueError("FusedActor needs Linear → LeakyReLU blocks followed by a GRUCell")
        if sub_rows < MIN_ROWS:
            raise ValueError(f"sub_rows must be at least {MIN_ROWS}, got {sub_rows}")

        def frozen(t: torch.Tensor) -> np.ndarray:
            return np.ascontiguousarray(t.detach().to("cpu", torch.float32).numpy())

        self.weights = tuple(frozen(m.weight) for m in linears)
        self.biases = tuple(frozen(m.bias) for m in linears)
        self.slopes = np.array(slopes, dtype=np.float32)  # leaky_relu's slope as float32, as torch's kernel
        gru = net.gru
        self.w_ih, self.b_ih = frozen(gru.weight_ih), frozen(gru.bias_ih)
        self.w_hh, self.b_hh = frozen(gru.weight_hh), frozen(gru.bias_hh)
        self.w_out, self.b_out = frozen(net.head.weight), frozen(net.head.bias)
        self.in_dim = int(linears[0].in_features)
        self.gru_size = int(gru.hidden_size)
        self.widths = [int(m.out_features) for m in linears]
        self.out_dim = int(net.head.out_features)
        self.sub_rows = int(sub_rows)
        self.fn = blas_sgemm() if blas else None
        self._mkl_threads = _mkl_local_threads()
        rows = self.sub_rows + MIN_ROWS - 1
        self.hidden = tuple(np.zeros((rows, w), dtype=np.float32) for w in self.widths)
        self.gi = np.zeros((rows, 3 * self.gru_size), dtype=np.float32)
        self.gh = np.zeros((rows, 3 * self.gru_size), dtype=np.float32)
        self._h_pad = np.zeros((MIN_ROWS, self.gru_size), dtype=np.float32)
        self.capacity = -1
        self._ensure(max(capacity, MIN_ROWS))

    def _ensure(self, rows: int) -> None:
        """(Re)allocate the input and output buffers for at least ``rows`` rows."""
        if rows <= self.capacity:
            return
        self.capacity = rows
        self.x = np.zeros((rows, self.in_dim), dtype=np.float32)
        self.out = np.zeros((rows, self.out_dim), dtype=np.float32)

    def inputs(self, rows: int) -> np.ndarray:
        """The input buffer's first ``rows`` rows ``(rows, in_dim)``, to fill before :meth:`step`."""
        self._ensure(max(rows, MIN_ROWS))
        return self.x[:rows]

    def step(self, rows: int, h: np.ndarray) -> np.ndarray:
        """One step on the first ``rows`` rows of the input buffer: ``h`` ``(rows, H)`` float32
        (C-contiguous) becomes the new memory in place; returns the head's output ``(rows, out_dim)``
        before its tanh (a view of a buffer, valid until the next call). Fewer than :data:`MIN_ROWS` rows
        are computed padded to that many (zero inputs and memories in the padding).
        """
        if rows < MIN_ROWS:
            self.x[rows:MIN_ROWS] = 0.0
            pad = self._h_pad
            pad[:] = 0.0
            pad[:rows] = h
            self._forward(MIN_ROWS, pad)
            h[:] = pad[:rows]
            return self.out[:rows]
        self._forward(rows, h)
        return self.out[:rows]

    def _forward(self, rows: int, h: np.ndarray) -> None:
        """One step on ``rows`` rows, MKL on one thread (with several, MKL splits calls of 5 to 11 rows
        between its threads and computes them by other kernels: a row's results would depend on the thread
        count, and these small products gain nothing from threads)."""
        one_thread = self._mkl_threads
        before = one_thread(1) if one_thread is not None else 0
        try:
            self._forward_rows(rows, h)
        finally:
            if one_thread is not None:
                one_thread(before)

    def _forward_rows(self, rows: int, h: np.ndarray) -> None:
        x, out = self.x[:rows], self.out[:rows]
        if self.fn is not None:
            actor_forward(
                self.fn,
                x,
                h,
                self.weights,
                self.biases,
                self.slopes,
                self.w_ih,
                self.b_ih,
                self.w_hh,
                self.b_hh,
                self.w_out,
                self.b_out,
                self.hidden,
                self.gi,
                self.gh,
                out,
                self.sub_rows,
            )
            return
        self._forward_torch(x, h, out)

    def _forward_torch(self, x: np.ndarray, h: np.ndarray, out: np.ndarray) -> None:
        """:func:`actor_forward` with ``torch.mm`` for the products (the same sub-blocks and results)."""
        t = torch.from_numpy
        rows, start = x.shape[0], 0
        with torch.inference_mode():
            while start < rows:
                stop = min(start + self.sub_rows, rows)
                if rows - stop < MIN_ROWS:
                    stop = rows
                n = stop - start
                a = x[start:stop]
                for w, b, slope, y in zip(self.weights, self.biases, self.slopes, self.hidden, strict=True):
                    torch.mm(t(a), t(w).t(), out=t(y[:n]))
                    _bias_leaky_relu_all(y[:n], b, slope)
                    a = y[:n]
                hb = h[start:stop]
                torch.mm(t(a), t(self.w_ih).t(), out=t(self.gi[:n]))
                torch.mm(t(hb), t(self.w_hh).t(), out=t(self.gh[:n]))
                gru_pointwise(self.gi[:n], self.gh[:n], self.b_ih, self.b_hh, hb)
                o = out[start:stop]
                torch.mm(t(hb), t(self.w_out).t(), out=t(o))
                _add_bias(o, self.b_out)
                start = stop
