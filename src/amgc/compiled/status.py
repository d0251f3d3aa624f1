"""Status codes of the kernels (pure Python; no numba needed): a kernel returns one and never
raises. Re-exported by :mod:`amgc.compiled.core`."""

from __future__ import annotations

#: Kernels return an integer status and never raise.
OK = 0
#: An input is NaN or infinite; nothing was written.
NON_FINITE = 1
#: An input or workspace array has the wrong shape; nothing was written.
BAD_SHAPE = 2
#: The Cholesky factorisation of ``M(q)`` failed.
NOT_POSITIVE_DEFINITE = 3
#: AMGC: the MGC part of the tick is done, the adaptation must run on the reference path.
ADAPT_FALLBACK = 4
#: An input is finite but beyond the magnitude bound of the public dynamics
#: (:data:`amgc._validation.MAX_JOINT_STATE`, ``MAX_JOINT_EFFORT``); nothing was written.
OUT_OF_RANGE = 5
