"""Bit-set kernels of the branch and bound: popcounts, set bits, bounds on what a word of classes weighs."""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def popcount(typingctx, word):
    """Set bits of a uint64 (LLVM's ctpop: one instruction on CPUs that have it)."""
    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])
    return types.uint64(types.uint64), codegen



@intrinsic
def _trailing_zeros(typingctx, word):
    """Index of the lowest set bit of a nonzero uint64 (LLVM's cttz)."""
    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))
    return types.uint64(types.uint64), codegen



@njit(cache=True, nogil=True, inline="always")
def _weight_of(word, base, w):
    """Sum of w over the set bits of one word whose bit 0 is class ``base``."""
    x = 0
    while word:
        x += w[base + _trailing_zeros(word)]
        word &= word - np.uint64(1)
    return x



@njit(cache=True, nogil=True, inline="always")
def set_bits(out, rows, n):
    """Set the bits of the first n entries of ``rows`` in ``out``."""
    for t in range(n):
        out[rows[t] >> 6] |= np.uint64(1) << np.uint64(rows[t] & 63)



@njit(cache=True, nogil=True, inline="always")
def missing_over(rest, bits_u, w, span, limit):
    """Whether the classes of ``rest`` that u does not see weigh more than ``limit``: by each
    word's set bits times its lightest class weight (most checks fail, and fail on that, so it
    is summed four words at a time without a branch), then its heaviest, then class by class
    only when those bounds leave it open."""
    n_words = len(rest)
    lo = 0
    for t0 in range(0, n_words, 4):
        for t in range(t0, min(t0 + 4, n_words)):
            lo += np.int64(popcount(rest[t] & ~bits_u[t])) * span[0, t]
        if lo > limit:
            return True
    hi = 0
    for t in range(n_words):
        hi += np.int64(popcount(rest[t] & ~bits_u[t])) * span[1, t]
    if hi <= limit:
        return False
    x = 0
    for t in range(n_words):
        word = rest[t] & ~bits_u[t]
        if word:
            x += _weight_of(word, t * 64, w)
            if x > limit:
                return True
    return False
