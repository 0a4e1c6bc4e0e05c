"""Sensor models: encoder quantisation, LVDT / strain-gauge ADC steps, additive noise.

A plant's :class:`~flexid.plants.SignalSpec` gives each output its default resolution
(encoder counts per revolution, LVDT rad per bit, ...). :func:`apply_sensors` turns
the noise-free values of :meth:`Plant.measure` into what a data-acquisition system
records: ``round((x + noise) / resolution) * resolution``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from flexid.data import Signal
from flexid.errors import OptionError
from flexid.plants.base import Plant, SignalSpec

__all__ = ["SensorOptions", "quantize", "apply_sensors"]


@dataclass(frozen=True)
class SensorOptions:
    """How outputs are measured.

    Attributes
    ----------
    quantize : bool
        Round each output to its resolution (default True).
    noise : mapping of str to float
        Standard deviation of additive white noise per signal, in the signal's units
        (applied before quantisation). Signals not named get none.
    resolution : mapping of str to float
        Overrides of the plants' default resolutions (e.g. a 2^20 counts/rev encoder).
    """

    quantize: bool = True
    noise: Mapping[str, float] | None = None
    resolution: Mapping[str, float] | None = None


def quantize(x: np.ndarray, resolution: float | None) -> np.ndarray:
    """Round ``x`` to multiples of ``resolution`` (no-op for None)."""
    if resolution is None:
        return np.asarray(x, float)
    if not resolution > 0:
        raise OptionError(f"sensor: resolution must be > 0, got {resolution}")
    return np.round(np.asarray(x, float) / resolution) * resolution


def apply_sensors(plant: Plant, true_values: Mapping[str, np.ndarray], inputs: Mapping[str, np.ndarray],
                  rng: np.random.Generator, options: SensorOptions) -> dict[str, Signal]:
    """Build the recorded signals: inputs as applied, outputs through the sensor model.

    Parameters
    ----------
    plant : Plant
    true_values : mapping of str to ndarray, shape (N,)
        Noise-free outputs (:meth:`Plant.measure`).
    inputs : mapping of str to ndarray, shape (N,)
        Applied inputs (recorded exactly, as the controller commands them).
    rng : numpy.random.Generator
    options : SensorOptions

    Returns
    -------
    dict of str to Signal
        Inputs first, then outputs, in the plant's signal order.
    """
    specs: dict[str, SignalSpec] = {s.name: s for s in plant.signal_specs()}
    noise = dict(options.noise or {})
    res_over = dict(options.resolution or {})
    unknown = sorted((set(noise) | set(res_over)) - set(specs))
    if unknown:
        raise OptionError(f"sensor: unknown signal(s) {unknown} for plant '{plant.name}' "
                          f"(has: {', '.join(specs)})")
    out: dict[str, Signal] = {}
    for name, spec in specs.items():
        if spec.role == "input":
            if name in inputs:
                out[name] = Signal(name, inputs[name], spec.units, spec.quantity, spec.axis, None, "input")
            continue
        if name not in true_values:
            continue
        x = np.asarray(true_values[name], float)
        sd = noise.get(name, 0.0)
        if sd < 0:
            raise OptionError(f"sensor: noise for '{name}' must be >= 0, got {sd}")
        if sd > 0:
            x = x + rng.normal(0.0, sd, x.shape)
        res = res_over.get(name, spec.resolution)
        if options.quantize and res is not None:
            x = quantize(x, res)
        out[name] = Signal(name, x, spec.units, spec.quantity, spec.axis,
                           res if options.quantize else None, "output")
    return out
