"""Shared signal processing: prefilters, derivatives, Fourier coefficients, excitations, trajectories.

Pure functions of numpy arrays (no I/O). Time runs along the last axis unless an
``axis`` option says otherwise; sample rates ``fs`` are in Hz, frequencies ``*_hz`` in Hz.
"""

from flexid.signals.derivatives import (
    Derivatives,
    central_difference,
    derivatives,
    filtered_derivative,
    KalmanDetails,
    gear5,
    kalman_derivative,
    savgol_derivative,
)
from flexid.signals.excitation import (
    SteppedSinePlan,
    SteppedSineSegments,
    SteppedSineSignal,
    OddMultisine,
    band_limited_noise,
    multisine,
    random_odd_multisine,
    ramp,
    stepped_sine_plan,
    stepped_sine_signal,
    steps,
)
from flexid.signals.frf import FrequencyResponse, ci_radius, lpm_frf, periodic_frf, welch_frf
from flexid.signals.filters import Prefilter, butterworth, parse_prefilter
from flexid.signals.fourier import fourier_coefficient, integer_periods, per_period_coefficients
from flexid.signals.preprocess import DETREND_KINDS, Trend, detrend
from flexid.signals.trajectories import (
    PolyTrajectory,
    TrajectorySamples,
    line_profile,
    poly5,
    poly5_limited,
    poly9,
    poly_limited,
)

__all__ = [
    "DETREND_KINDS", "Trend", "detrend",
    "Prefilter", "butterworth", "parse_prefilter",
    "Derivatives", "gear5", "central_difference", "filtered_derivative", "savgol_derivative", "derivatives",
    "kalman_derivative", "KalmanDetails",
    "fourier_coefficient", "integer_periods", "per_period_coefficients",
    "FrequencyResponse", "ci_radius", "welch_frf", "lpm_frf", "periodic_frf",
    "band_limited_noise", "multisine", "OddMultisine", "random_odd_multisine", "SteppedSinePlan", "SteppedSineSegments", "SteppedSineSignal",
    "stepped_sine_plan", "stepped_sine_signal", "ramp", "steps",
    "PolyTrajectory", "TrajectorySamples", "poly5", "poly9", "poly5_limited", "poly_limited", "line_profile",
]
