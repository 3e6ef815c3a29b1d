"""ISO 8608 road-roughness spectra and seeded road-profile synthesis (pure functions).

ISO 8608 classifies a road by its displacement power spectral density (PSD)

    G_d(n) = G_d(n0) · (n / n0)^(-w),    n0 = 0.1 cycle/m,  w = 2,

where n is the spatial frequency [cycle/m]. The classes A–H are given by the
geometric mean of G_d(n0) in each class (A: 16e-6 m³, each class ×4), and the
class *boundaries* A–B, B–C, …, G–H by the values between them (A–B: 32e-6 m³,
each boundary ×4). The paper (Sec. 2.2, "ISO 8086", a misprint for ISO 8608,
``docs/model.md``) uses the boundaries A–B, C–D and E–F, following
Agostinacchio et al. (2014), whose profile is a sum of cosines of amplitude

    √Δn · 2^k · 10⁻³ · (n0 / n_i),   k = 3 (A–B), 4 (B–C), …, 9 (G–H),

with random phases, i.e. G_d(n0) = (2^k · 10⁻³)² / 2. That amplitude is
√(2 · G_d(n_i) · Δn) for w = 2; :func:`synthesize_profile` uses the latter
form so that other waviness values work too.

Everything here is a pure function of its arguments: the same seed gives the same
profile on every machine (numpy's default ``Generator``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdident.errors import ConfigError

#: Reference spatial frequency n0 of ISO 8608 [cycle/m].
REFERENCE_SPATIAL_FREQUENCY = 0.1
#: Waviness w of ISO 8608 (slope of the log-log PSD) [-].
WAVINESS = 2.0
#: Spatial band of the paper's profiles (Agostinacchio et al. 2014) [cycle/m].
DEFAULT_BAND = (0.011, 2.83)

_CLASS_LETTERS = "ABCDEFGH"

#: G_d(n0) [m³] of the ISO 8608 classes A–H (geometric mean of each class).
CLASS_LEVELS: dict[str, float] = {
    letter: 16e-6 * 4.0**index for index, letter in enumerate(_CLASS_LETTERS)
}
#: G_d(n0) [m³] of the class boundaries A–B … G–H: (2^k · 10⁻³)² / 2, k = 3 … 9.
BOUNDARY_LEVELS: dict[str, float] = {
    f"{lower}-{upper}": (2.0 ** (index + 3) * 1e-3) ** 2 / 2.0
    for index, (lower, upper) in enumerate(zip(_CLASS_LETTERS, _CLASS_LETTERS[1:], strict=False))
}
#: Every road name accepted by :func:`road_level`, classes and boundaries.
ROAD_LEVELS: dict[str, float] = {**CLASS_LEVELS, **BOUNDARY_LEVELS}


def normalise_road_name(name: str) -> str:
    """Canonical spelling of a road name: upper case, en dash or space written as ``-``.

    ``"c–d"``, ``"C - D"`` and ``"C-D"`` all give ``"C-D"``.
    """
    text = str(name).strip().upper().replace("–", "-").replace("—", "-").replace(" ", "")
    return text


def road_level(name: str) -> float:
    """G_d(n0) of an ISO 8608 class (``"A"`` … ``"H"``) or boundary (``"A-B"`` … ``"G-H"``).

    Parameters
    ----------
    name
        Road class or class boundary, e.g. ``"C-D"`` (an en dash is accepted).

    Returns
    -------
    float
        Displacement PSD at n0 = 0.1 cycle/m [m³].

    Raises
    ------
    ConfigError
        If the name is not an ISO 8608 class or boundary.
    """
    key = normalise_road_name(name)
    if key not in ROAD_LEVELS:
        raise ConfigError(
            f"unknown road class {name!r}; expected one of {', '.join(ROAD_LEVELS)}",
            location="road class",
        )
    return ROAD_LEVELS[key]


def displacement_psd(
    spatial_frequency,
    level: float,
    reference_frequency: float = REFERENCE_SPATIAL_FREQUENCY,
    waviness: float = WAVINESS,
) -> np.ndarray:
    """ISO 8608 one-sided displacement PSD G_d(n) = G_d(n0) (n/n0)^-w.

    Parameters
    ----------
    spatial_frequency
        Spatial frequency n, positive [cycle/m].
    level
        G_d(n0), the PSD at the reference frequency [m³].
    reference_frequency
        n0 [cycle/m].
    waviness
        w [-].

    Returns
    -------
    numpy.ndarray
        G_d(n) [m³ = m²/(cycle/m)].
    """
    n = np.asarray(spatial_frequency, dtype=float)
    return level * (n / reference_frequency) ** (-waviness)


@dataclass(frozen=True)
class RoadProfile:
    """A synthesised road profile sampled at equal distance steps.

    Attributes
    ----------
    distance
        Distance along the road from 0 to the profile length [m].
    elevation
        Road elevation above its mean [m].
    name
        Road class or boundary it was drawn from (``"C-D"``), or ``""``.
    level
        G_d(n0) it was drawn from [m³].
    seed
        The seed of the random phases.
    band
        (lowest, highest) spatial frequency in the profile [cycle/m].
    """

    distance: np.ndarray
    elevation: np.ndarray
    name: str
    level: float
    seed: int
    band: tuple[float, float]

    @property
    def spacing(self) -> float:
        """Distance between samples [m]."""
        return float(self.distance[1] - self.distance[0])


def synthesize_profile(
    road: str | float,
    length: float,
    seed: int,
    *,
    band: tuple[float, float] = DEFAULT_BAND,
    spacing: float = 0.05,
    frequency_step: float | None = None,
    reference_frequency: float = REFERENCE_SPATIAL_FREQUENCY,
    waviness: float = WAVINESS,
) -> RoadProfile:
    """Seeded ISO 8608 road profile: a sum of cosines with random phases.

    h(x) = Σ_i √(2 G_d(n_i) Δn) · cos(2π n_i x + φ_i), with n_i = n_low + (i + ½)·Δn the
    centres of the Δn-wide bins that tile [n_low, n_high] (so that the variance Σ G_d(n_i) Δn
    is the midpoint rule for ∫ G_d dn; bins starting at n_low overstate it by 17 % for the
    paper's band at Δn = 1/300 cycle/m), and φ_i uniform on [0, 2π) drawn from
    ``numpy.random.default_rng(seed)`` (Agostinacchio et al. 2014; for w = 2 the amplitude
    is √Δn·2^k·10⁻³·n0/n_i).

    Parameters
    ----------
    road
        Road class or boundary name (``"C-D"``), or G_d(n0) itself [m³].
    length
        Profile length [m]; the paper drives 300 m.
    seed
        Seed of the random phases (a non-negative integer).
    band
        Lowest and highest spatial frequency (n_low, n_high) [cycle/m].
    spacing
        Distance between samples [m]; must resolve n_high (spacing < 1/(2 n_high)).
    frequency_step
        Δn [cycle/m]; default 1/length, the finest step a profile of that length resolves.
    reference_frequency
        n0 [cycle/m].
    waviness
        w [-].

    Returns
    -------
    RoadProfile
        Elevation sampled at 0, spacing, …, length [m].

    Raises
    ------
    ConfigError
        For an unknown road class, a non-positive length, spacing or band, a band
        that the spacing cannot resolve, or a negative seed.
    """
    if isinstance(road, str):
        name, level = normalise_road_name(road), road_level(road)
    else:
        name, level = "", float(road)
    low, high = (float(value) for value in band)
    step = 1.0 / length if frequency_step is None else float(frequency_step)
    _check_synthesis_arguments(level, length, seed, low, high, spacing, step)
    count = max(1, int(round((high - low) / step)))
    frequencies = low + step * (np.arange(count) + 0.5)  # bin centres: midpoint rule
    amplitudes = np.sqrt(
        2.0 * displacement_psd(frequencies, level, reference_frequency, waviness) * step
    )
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, frequencies.size)
    intervals = int(round(length / spacing))
    distance = spacing * np.arange(intervals + 1)
    if abs(step * spacing * intervals - 1.0) < 1e-9 and count <= intervals:
        elevation = _cosine_sum_fft(frequencies[0], amplitudes, phases, intervals, distance)
    else:
        elevation = np.zeros_like(distance)
        chunk = 2048  # keeps the cosine matrix below ~20 MB
        for start in range(0, distance.size, chunk):
            x = distance[start : start + chunk, None]
            elevation[start : start + chunk] = (
                np.cos(2.0 * np.pi * frequencies[None, :] * x + phases[None, :]) @ amplitudes
            )
    return RoadProfile(distance, elevation, name, level, int(seed), (low, high))


def _cosine_sum_fft(first, amplitudes, phases, intervals, distance):
    """Σ_i a_i cos(2π n_i x_j + φ_i) for n_i = first + i/L and x_j = j·L/N by one FFT.

    With Δn·Δx = 1/N the sum is Re[e^{2πi·first·x_j} Σ_i a_i e^{iφ_i} e^{2πi·ij/N}], an
    inverse DFT of length N (equal to the direct sum to rounding, ~1e-15 relative).
    """
    coefficients = np.zeros(intervals, dtype=complex)
    coefficients[: amplitudes.size] = amplitudes * np.exp(1j * phases)
    inner = np.fft.ifft(coefficients) * intervals  # Σ_i c_i e^{2πi ij/N}, j = 0..N-1
    inner = np.append(inner, inner[0])  # j = N wraps to j = 0
    return np.real(np.exp(2j * np.pi * first * distance) * inner)


def _check_synthesis_arguments(level, length, seed, low, high, spacing, step) -> None:
    """Raise :class:`ConfigError` for profile settings that cannot give a valid profile."""
    checks = (
        (np.isfinite(level) and level > 0, f"road level G_d(n0) must be positive, got {level}"),
        (np.isfinite(length) and length > 0, f"length must be positive, got {length} m"),
        (int(seed) == seed and seed >= 0, f"seed must be a non-negative integer, got {seed}"),
        (0 < low < high, f"band must satisfy 0 < low < high, got ({low}, {high}) cycle/m"),
        (spacing > 0, f"spacing must be positive, got {spacing} m"),
        (
            spacing < 0.5 / high,
            f"spacing {spacing} m cannot resolve {high} cycle/m (needs < {0.5 / high:.4g} m)",
        ),
        (step > 0, f"frequency step must be positive, got {step} cycle/m"),
    )
    for ok, message in checks:
        if not ok:
            raise ConfigError(message, location="road profile")
