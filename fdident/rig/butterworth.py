"""Zero-phase Butterworth low-pass without ``scipy.signal``.

The input conditioning (:mod:`fdident.rig.conditioning`) and the decimation of a record
(:func:`fdident.rig.signals.decimate_run`) low-pass a signal forwards and backwards through a
Butterworth filter. ``scipy.signal`` does that in a few microseconds, but importing it takes
about a second (it imports ``scipy.stats``), more than the conditioning of all 74 runs of
the Tab. 3 plan. This module does the same arithmetic without it:

- :func:`butter_lowpass`: ``scipy.signal.butter(order, cutoff, fs=rate, output="sos")``
  step by step (analog prototype poles, pre-warped cutoff, bilinear transform, sections
  paired nearest the unit circle last, the gain in the first), the same numpy operations in
  the same order;
- :func:`sosfiltfilt`: ``scipy.signal.sosfiltfilt(sos, x, padtype=..., padlen=...)`` for
  ``padtype`` ``"odd"`` or None: the odd extension, the steady-state start of
  ``sosfilt_zi`` (``lfilter_zi`` of each section, solved by numpy), and the recursion of
  ``sosfilt`` forwards and backwards in C (``butterworth.c``, compiled once and cached by
  :func:`fdident.integrate.build.shared_library`).

On this machine both give SciPy's numbers bit for bit (``tests/rig/test_butterworth.py``
compares them on the bundled and the external records and on random signals, to 1e-12 of
the signal's largest value, and bit for bit where the platform's rounding allows). Without a
C compiler :func:`sosfiltfilt` calls SciPy itself.
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from importlib.resources import files

import numpy as np

from fdident.errors import CompilerNotFoundError

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def butter_lowpass(order: int, cutoff: float, rate: float) -> np.ndarray:
    """Second-order sections of a digital Butterworth low-pass of ``order`` (even) at
    ``cutoff`` [Hz] for the sampling rate ``rate`` [Hz]: ``scipy.signal.butter(order,
    cutoff, btype="low", fs=rate, output="sos")``, shape (order / 2, 6).

    Raises ``ValueError`` for a cutoff outside (0, rate / 2) or an odd order.
    """
    order = int(order)
    if order < 2 or order % 2:
        raise ValueError(f"the filter order must be even and >= 2, got {order}")
    wn = np.asarray(float(cutoff), dtype=np.float64) / (float(rate) / 2)
    if not 0 < wn < 1:
        raise ValueError(f"the cutoff {cutoff} Hz must lie within (0, {float(rate) / 2}) Hz")
    # Analog prototype (buttap): poles on the unit circle's left half, no zeros, gain 1.
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    poles = -np.exp(1j * np.pi * m / (2 * order))
    # Pre-warped cutoff for fs = 2 (the normalised digital frequency), lp2lp_zpk, bilinear_zpk.
    warped = float(2 * 2.0 * np.tan(np.pi * wn / 2.0))
    poles = warped * poles
    gain = 1.0 * warped**order
    fs2 = 2.0 * 2.0
    zeros_analog = np.asarray([], dtype=np.float64)
    digital_poles = (fs2 + poles) / (fs2 - poles)
    digital_zeros = np.concatenate(((fs2 + zeros_analog) / (fs2 - zeros_analog),
                                    -np.ones(order)))  # fmt: skip
    gain = gain * np.real(np.prod(fs2 - zeros_analog) / np.prod(fs2 - poles))
    return _zpk2sos_nearest(digital_zeros, digital_poles, gain)


def _cplxreal(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy.signal's ``_cplxreal``: the complex values (positive imaginary part, averaged
    with their conjugates) and the real ones, each sorted."""
    tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real = abs(z.imag) <= tol * abs(z)
    zr = z[real].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real]
    zp, zn = z[z.imag > 0], z[z.imag < 0]
    if len(zp) != len(zn) or np.any(abs(zp - zn.conj()) > tol * abs(zn)):
        raise ValueError("a complex pole without its conjugate")
    return (zp + zn.conj()) / 2, zr


def _section(zeros, poles) -> np.ndarray:
    """One section's b0 b1 b2 a0 a1 a2 (zpk2tf of two zeros and two poles, gain 1)."""
    row = np.zeros(6)
    row[:3] = np.multiply(np.asarray(1.0), np.poly(np.asarray(zeros)))
    row[3:] = np.poly(np.asarray(poles))
    return row


def _zpk2sos_nearest(z: np.ndarray, p: np.ndarray, k: float) -> np.ndarray:
    """scipy.signal's ``zpk2sos(z, p, k)`` with its default pairing ('nearest') for what an
    even-order Butterworth low-pass has: every zero real (at -1), the poles in conjugate
    pairs."""
    n_sections = len(p) // 2
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    if np.iscomplexobj(z) or z.size != 2 * n_sections:
        raise ValueError("a Butterworth low-pass has real zeros only")
    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):
        worst = np.argmin(np.abs(1 - np.abs(p)))  # the pole nearest the unit circle
        p1 = p[worst]
        p = np.delete(p, worst)
        if np.isreal(p1):
            raise ValueError("an even-order Butterworth low-pass has no real pole")
        p2 = p1.conj()
        z1_idx = np.argsort(np.abs(z - p1))[0]
        z1 = z[z1_idx]
        z = np.delete(z, z1_idx)
        z2_idx = np.argsort(np.abs(z - p1))[0]
        z2 = z[z2_idx]
        z = np.delete(z, z2_idx)
        sos[si] = _section([z1, z2], [p1, p2])
    sos[0][:3] *= k
    return sos


def sosfilt_zi(sos: np.ndarray) -> np.ndarray:
    """The states of each section at a unit step's steady state (``scipy.signal.sosfilt_zi``),
    shape (sections, 2)."""
    sos = np.asarray(sos, dtype=float)
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for section in range(sos.shape[0]):
        b, a = sos[section, :3], sos[section, 3:]
        if a[0] != 1.0:
            b, a = b / a[0], a / a[0]
        # lfilter_zi: (I - A) zi = B with A the companion matrix of a, transposed
        i_minus_a = np.eye(2) - np.array([[-a[1] / (1.0 * a[0]), 1.0],
                                          [-a[2] / (1.0 * a[0]), 0.0]])  # fmt: skip
        zi[section] = scale * np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])
        scale *= np.sum(b) / np.sum(a)
    return zi


def sosfiltfilt(sos: np.ndarray, x: np.ndarray, padtype: str | None = "odd",
                padlen: int | None = None) -> np.ndarray:  # fmt: skip
    """``scipy.signal.sosfiltfilt(sos, x, padtype=padtype, padlen=padlen)`` of a 1-D ``x``,
    for ``padtype`` ``"odd"`` or None (no padding); a new array."""
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if sos.ndim != 2 or sos.shape[1] != 6 or x.ndim != 1:
        raise ValueError("sos must be (sections, 6) and x one-dimensional")
    if padtype not in ("odd", None):
        raise ValueError(f"padtype must be 'odd' or None, got {padtype!r}")
    library = _library()
    if library is None:
        from scipy.signal import sosfiltfilt as scipy_sosfiltfilt

        return scipy_sosfiltfilt(sos, x, padtype=padtype, padlen=padlen)
    if padtype is None:
        edge = 0
    elif padlen is None:
        ntaps = 2 * sos.shape[0] + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
        edge = 3 * int(ntaps)
    else:
        edge = int(padlen)
    if x.shape[0] <= edge:
        raise ValueError(f"the signal must be longer than padlen, which is {edge}")
    if edge > 0:  # scipy.signal's odd_ext
        extended = np.concatenate((2 * x[0:1] - x[edge:0:-1], x,
                                   2 * x[-1:] - x[-2 : -(edge + 2) : -1]))  # fmt: skip
    else:
        extended = np.array(x, dtype=np.float64, order="C")
    extended = np.ascontiguousarray(extended, dtype=np.float64)
    zi = np.ascontiguousarray(sosfilt_zi(sos))
    status = library.sosfiltfilt(sos.ctypes.data_as(_DOUBLE_P), ctypes.c_int(sos.shape[0]),
                                 zi.ctypes.data_as(_DOUBLE_P),
                                 extended.ctypes.data_as(_DOUBLE_P),
                                 ctypes.c_long(extended.shape[0]))  # fmt: skip
    if status != 0:
        raise ValueError(f"at most 32 sections, got {sos.shape[0]}")
    return extended[edge : extended.shape[0] - edge] if edge > 0 else extended


@lru_cache(maxsize=1)
def _library():
    """The compiled recursion (cached on disk), or None without a C compiler."""
    from fdident.integrate.build import find_compiler, shared_library

    try:
        compiler = find_compiler()
    except CompilerNotFoundError:
        return None
    flags = () if compiler.kind == "msvc" else ("-ffp-contract=off",)
    source = files("fdident.rig").joinpath("butterworth.c").read_text()
    library = ctypes.CDLL(str(shared_library("butterworth", {"butterworth.c": source},
                                             compiler=compiler, extra_flags=flags)))  # fmt: skip
    library.sosfiltfilt.restype = ctypes.c_int
    library.sosfiltfilt.argtypes = [_DOUBLE_P, ctypes.c_int, _DOUBLE_P, _DOUBLE_P,
                                    ctypes.c_long]  # fmt: skip
    return library
