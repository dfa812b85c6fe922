# Copyright 2026 hand_kinematics contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
#
# SPDX-License-Identifier: Apache-2.0
"""
The one compiled kernel's loader: numba if it can be used, else the numpy reference.

The per-frame arithmetic may run in one compiled kernel (numba, ``cache=True``); the numpy
implementation stays the readable reference and is the fallback when the kernel cannot load
(numba missing or broken, or ``HAND_KINEMATICS_KERNEL=numpy`` in the environment). The
fallback is said once, in the log (logger ``hand_kinematics.compiled``), with the reason.

Usage in a kernel module::

    from hand_kinematics.compiled import jit, kernel_available

    @jit
    def _solve_frame(...):
        ...

``jit`` compiles with ``nopython=True, cache=True``; ``fastmath={'contract'}`` only (LLVM may
fuse ``a * b + c`` into one FMA instruction, one rounding instead of two: about 4 % less
time per frame, results within 1e-14 of the reference as before; no flag that changes NaN,
infinity or signed-zero semantics, since the results must equal the reference to 1e-9) and
``error_model='numpy'`` (a division by zero gives inf or NaN as in
the numpy reference, instead of raising: no zero test before every division, about 6 % of
the closed form's time, bit-identical results), ``jit(parallel=True)`` for a ``prange``
batch. numba's cache is keyed on a kernel module's source, not on these options: after
changing them in a source tree, delete the kernels' ``__pycache__/*.nbi`` and ``*.nbc``.
Where numba is unavailable ``jit`` returns the function unchanged; callers check
:func:`kernel_available` and use the numpy reference instead of calling an uncompiled
kernel.
"""

import logging
import os
from typing import Callable, Optional, Type

__all__ = ['choose_kernel', 'ENVIRONMENT_VARIABLE', 'jit', 'kernel_available',
           'kernel_unavailable_reason', 'KERNELS', 'prange']

#: The ``kernel=`` choices of the classes with a compiled path: the kernel where it loads, the
#: kernel (or an error), or the numpy reference.
KERNELS = ('auto', 'numba', 'numpy')

#: Set to ``numpy`` to force the reference (e.g. to compare, or where numba misbehaves).
ENVIRONMENT_VARIABLE = 'HAND_KINEMATICS_KERNEL'

_LOG = logging.getLogger(__name__)

#: numba's fastmath flags (see the module docstring): FMA contraction only.
_FASTMATH = ('contract',)


def _load():
    """Return (numba module or None, reason it is not used or '')."""
    choice = os.environ.get(ENVIRONMENT_VARIABLE, '').strip().lower()
    if choice == 'numpy':
        return None, f'{ENVIRONMENT_VARIABLE}=numpy'
    if choice not in ('', 'numba'):
        return None, (f'{ENVIRONMENT_VARIABLE}={choice!r} is neither numba nor numpy; using '
                      'numpy')
    try:
        import numba
    except Exception as exc:  # noqa: BLE001 - any import failure: the reference runs
        return None, f'numba cannot be imported ({exc.__class__.__name__}: {exc})'
    return numba, ''


_NUMBA, _REASON = _load()
_SAID = False

if _NUMBA is not None:
    prange = _NUMBA.prange
else:
    prange = range


def kernel_available() -> bool:
    """
    Return True if the compiled kernel can be used; say once in the log if it cannot.

    The message names the reason and that the numpy reference runs instead (slower).
    """
    global _SAID
    if _NUMBA is None and not _SAID:
        _SAID = True
        _LOG.warning('compiled kernel unavailable: %s; using the numpy reference (same '
                     'results, slower)', _REASON)
    return _NUMBA is not None


def kernel_unavailable_reason() -> Optional[str]:
    """Return why the kernel is not used, or None if it is."""
    return None if _NUMBA is not None else _REASON


def jit(function: Optional[Callable] = None, *, parallel: bool = False):
    """
    Compile ``function`` with numba (nopython, cached); unchanged where numba is unavailable.

    Usable as ``@jit`` or ``@jit(parallel=True)``.
    """
    def wrap(f):
        if _NUMBA is None:
            return f
        return _NUMBA.njit(cache=True, fastmath=set(_FASTMATH), error_model='numpy',
                           parallel=parallel, nogil=True)(f)
    return wrap if function is None else wrap(function)


def choose_kernel(kernel: str, unavailable: Type[Exception] = RuntimeError) -> str:
    """
    Return the implementation a ``kernel=`` choice runs: ``'numba'`` or ``'numpy'``.

    Parameters
    ----------
    kernel : {'auto', 'numba', 'numpy'}
        ``'auto'``: the kernel where :func:`kernel_available`, else numpy.
    unavailable : type of Exception
        Raised (with the reason) for ``'numba'`` where the kernel cannot be used.

    Raises
    ------
    ValueError
        If ``kernel`` is not one of ``KERNELS``.

    """
    if not isinstance(kernel, str) or kernel not in KERNELS:
        raise ValueError(f'kernel must be one of {KERNELS}, got {kernel!r}')
    if kernel == 'numba' and not kernel_available():
        raise unavailable("kernel='numba': the compiled kernel cannot be used: "
                          f'{kernel_unavailable_reason()}')
    return 'numba' if kernel != 'numpy' and kernel_available() else 'numpy'
