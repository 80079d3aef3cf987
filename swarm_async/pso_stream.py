"""The PSO's random numbers: a counter-based stream, one per solve, the same in the compiled
kernel and in the numpy reference.

A solve takes **one** 64-bit key from the agent's seeded ``numpy.random.Generator``
(:func:`solve_key`); every random number of that solve is then a pure function of the key and
its position in the solve's stream (SplitMix64's output function applied to
``key + (index + 1) * golden gamma``, 53 bits -> [0, 1)). So a seed still fixes every run bit
for bit, the kernel draws its numbers inside compiled code without the GIL (no array of 64,000
uniforms made in Python per solve), and the numpy reference (:mod:`swarm_async.pso`), which asks
for the same blocks with :func:`uniform_block` / :func:`normal_block`, uses the very same numbers.

Layout of one solve's stream (``n`` particles of ``d`` coordinates each, ``nd = n * d``),
indices in the order of a particle-major, coordinate-minor flattening:

* ``[0, nd)``: initial positions (uniform in the box);
* ``[nd, 3 nd)``: warm-start noise, one standard normal per coordinate of the seeded particles
  (Box-Muller on the uniform pair ``nd + 2 m``, ``nd + 2 m + 1`` for normal ``m``);
* ``[3 nd, 4 nd)``: initial velocities;
* iteration ``it``: ``r1`` at ``[4 nd + 2 it nd, 4 nd + (2 it + 1) nd)``, ``r2`` the next ``nd``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["solve_key", "uniform_at", "normal_at", "uniform_block", "normal_block",
           "positions_offset", "noise_offset", "velocities_offset", "iteration_offset"]

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE = np.uint64(1)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


def solve_key(rng: np.random.Generator) -> np.uint64:
    """The key of one solve: the next 64 bits of the agent's generator."""
    return np.uint64(rng.bit_generator.random_raw())


@njit(cache=True, nogil=True, inline="always")
def uniform_at(key: np.uint64, index: int) -> float:
    """Uniform [0, 1) number ``index`` of the stream of ``key``."""
    z = key + (np.uint64(index) + _ONE) * _GAMMA
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * _TO_UNIT


@njit(cache=True, nogil=True, inline="always")
def normal_at(key: np.uint64, offset: int, m: int) -> float:
    """Standard normal ``m`` of the normal block starting at ``offset`` (Box-Muller)."""
    u1 = uniform_at(key, offset + 2 * m)
    u2 = uniform_at(key, offset + 2 * m + 1)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, nogil=True)
def _uniforms(key: np.uint64, offset: int, count: int) -> NDArray[np.float64]:
    out = np.empty(count)
    for i in range(count):
        out[i] = uniform_at(key, offset + i)
    return out


@njit(cache=True, nogil=True)
def _normals(key: np.uint64, offset: int, count: int) -> NDArray[np.float64]:
    out = np.empty(count)
    for m in range(count):
        out[m] = normal_at(key, offset, m)
    return out


def uniform_block(key: np.uint64, offset: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """Uniforms ``offset ..`` of the stream, as an array of ``shape`` (C order)."""
    return _uniforms(np.uint64(key), int(offset), int(np.prod(shape))).reshape(shape)


def normal_block(key: np.uint64, offset: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """Standard normals of the normal block at ``offset``, as an array of ``shape``."""
    return _normals(np.uint64(key), int(offset), int(np.prod(shape))).reshape(shape)


@njit(cache=True, nogil=True, inline="always")
def positions_offset(nd: int) -> int:
    return 0


@njit(cache=True, nogil=True, inline="always")
def noise_offset(nd: int) -> int:
    return nd


@njit(cache=True, nogil=True, inline="always")
def velocities_offset(nd: int) -> int:
    return 3 * nd


@njit(cache=True, nogil=True, inline="always")
def iteration_offset(nd: int, iteration: int, which: int) -> int:
    """Start of ``r1`` (``which`` 0) or ``r2`` (1) of ``iteration``."""
    return 4 * nd + (2 * iteration + which) * nd
