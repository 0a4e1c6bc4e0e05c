"""A structured inventory of a recording (what ``flexid inspect`` prints)."""

from __future__ import annotations

from typing import Any

from flexid.data.model import Recording

__all__ = ["inventory", "format_inventory"]


def inventory(rec: Recording) -> dict[str, Any]:
    """Experiments, kinds, signals with units, lengths and sample rates, as a JSON-able dict."""
    exps = []
    for e in rec:
        d: dict[str, Any] = {
            "name": e.name, "kind": e.kind, "sample_rate_hz": e.sample_rate, "n_samples": e.n_samples,
            "duration_s": e.duration if e.sample_rate else None,
            "signals": [{"name": s.name, "units": s.units, "length": len(s), "quantity": s.quantity,
                         "role": s.role, "axis": s.axis, "resolution": s.resolution} for s in e.signals.values()],
        }
        if e.pose is not None:
            d["pose_rad"] = list(e.pose)
        if e.clamped:
            d["clamped"] = list(e.clamped)
        if e.excited:
            d["excited"] = list(e.excited)
        if e.segments is not None:
            d["n_segments"] = len(e.segments)
            d["frequency_range_hz"] = [float(e.segments.frequency.min()), float(e.segments.frequency.max())]
        exps.append(d)
    return {
        "path": rec.path, "sha256": rec.sha256, "source": rec.source, "setup": rec.setup,
        "description": rec.description, "experiments": exps,
        "nominal": {k: {"value": p.value, "units": p.units} for k, p in rec.nominal.items()},
        "truth": {k: {"value": p.value, "units": p.units} for k, p in rec.truth.items()},
    }


def format_inventory(rec: Recording) -> str:
    """A readable multi-line inventory."""
    lines = [f"{rec.path or '<memory>'}: {rec.source} recording" + (f" of '{rec.setup}'" if rec.setup else "")]
    if rec.description:
        lines.append(f"  {rec.description}")
    for e in rec:
        rate = f"{e.sample_rate:g} Hz, {e.n_samples} samples ({e.duration:g} s)" if e.sample_rate else \
            f"{e.n_samples} rows"
        extra = f", {len(e.segments)} segments" if e.segments is not None else ""
        pose = f", pose {[round(p, 4) for p in e.pose]} rad" if e.pose is not None else ""
        lines.append(f"  experiment '{e.name}' [{e.kind}] {rate}{extra}{pose}")
        for s in e.signals.values():
            role = f" {s.role}" if s.role else ""
            res = f", resolution {s.resolution:.4g}" if s.resolution else ""
            lines.append(f"    {s.name:<22} [{s.units}]{role}{res}")
    if rec.nominal:
        lines.append("  nominal: " + ", ".join(f"{k} = {p.value:g} {p.units}" for k, p in rec.nominal.items()))
    if rec.truth:
        lines.append("  truth: " + ", ".join(f"{k} = {p.value:g} {p.units}" for k, p in rec.truth.items()))
    return "\n".join(lines)
