"""What the design options types share: the near-target options and the read-back of a controller file.

Each design method has one options type (a frozen dataclass of
:func:`flexid.identify.options.option` fields: :class:`flexid.control.linear.StateFeedbackOptions`,
:class:`flexid.control.decoupling.DecouplingOptions`, :class:`flexid.control.scara.ScaraLawOptions`). The design function takes its
fields as keywords (:func:`~flexid.identify.options.takes_options`), checks them once,
and writes the ones its runtime needs into the controller's ``settings``, some under a
settings key with units (``deadband`` -> ``deadband_rad_s``: the type's ``SETTINGS_KEYS``).
The runtime reads them back **into the same type** with :func:`settings_options`, so a key
a controller file lacks takes the design's own default, and a hand-edited value breaks
the same rule a design option would.

The near-target options (integral action, phasing out, Coulomb compensation) mean the
same in the one-link and the two-link laws (thesis eq. 3.27-3.29, 5.21, 8.11-8.12); their
fields are made here once, so both types (and ``flexid design``) spell and explain them
alike.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from flexid.errors import OptionError
from flexid.identify.options import build_options, finite_positive, finite_real, option

__all__ = ["settings_options", "refuse_inapplicable", "deadband_option", "fraction_option", "ramp_option", "integral_option",
           "phasing_option", "phasing_scope_option", "phase_compensation_option", "is_poles", "is_pair"]


def settings_options(cls: type, settings: Mapping[str, Any], who: str) -> Any:
    """The options object of type ``cls`` a controller's ``settings`` were designed with.

    Every field listed in ``cls.SETTINGS_KEYS`` (field -> settings key) is read from
    ``settings`` when present; a missing key takes the field's default (the design's).

    Parameters
    ----------
    cls : type
        The method's options type.
    settings : mapping
        ``Controller.settings`` (from a design or a controller file).
    who : str
        Prefix of the messages (the controller).

    Raises
    ------
    OptionError
        A stored value that breaks its option's rule (a hand-edited file).
    """
    keys: Mapping[str, str] = getattr(cls, "SETTINGS_KEYS")
    values = {name: settings[key] for name, key in keys.items() if key in settings}
    try:
        return build_options(cls, who, values)
    except OptionError as e:
        raise OptionError(f"{e} (in the controller settings)") from None


def refuse_inapplicable(who: str, options: Any, applies: tuple[str, ...]) -> None:
    """Refuse an option set away from its default that method ``who`` does not use.

    Raises
    ------
    OptionError
        ``"rigid-decoupling: integral does not apply (its options: task, ...)"``.
    """
    bad = [f.name for f in dataclasses.fields(options) if f.name not in applies
           and getattr(options, f.name) != f.default]
    if bad:
        raise OptionError(f"{who}: {', '.join(bad)} {'does' if len(bad) == 1 else 'do'} not apply "
                          f"(its options: {', '.join(applies)})")


def is_poles(v: Any) -> bool:
    """True for a non-empty sequence of finite (complex) numbers."""
    try:
        return len(v) > 0 and all(finite_real(complex(p).real) and finite_real(complex(p).imag) for p in v)
    except TypeError:
        return False


def is_pair(v: Any) -> bool:
    """True for a sequence of two finite real numbers."""
    return isinstance(v, (tuple, list)) and len(v) == 2 and all(finite_real(x) for x in v)


def deadband_option() -> Any:
    """The Coulomb compensation's velocity dead band ``th'_tr`` [rad/s] (eq. 8.11)."""
    return option(0.01, "Coulomb compensation velocity dead band [rad/s] (eq. 8.11).", units="rad/s",
                  rule="a finite velocity > 0 rad/s", check=finite_positive)


def fraction_option() -> Any:
    """The compensated part of the Coulomb friction (eq. 8.11)."""
    return option(0.9, "Compensated part of the Coulomb friction (eq. 8.11: 0.9).", units="1", rule="in [0, 1]",
                  check=lambda v: finite_real(v) and 0 <= v <= 1)


def ramp_option() -> Any:
    """The linear ramp of eq. 8.12 inside the dead band."""
    return option(False, "Coulomb compensation: linear ramp inside the dead band (eq. 8.12) instead of zero.")


def integral_option() -> Any:
    """The integral action near the target (eq. 3.27), on by default (``--no-integral``)."""
    return option(True, "Integral action near the target (eq. 3.27).", negated="No integral action near the target.")


def phasing_option() -> Any:
    """The phasing out of the feedback near the target (eq. 3.28-3.29), on by default."""
    return option(True, "Phasing out of the feedback near the target (eq. 3.28-3.29).",
                  negated="No phasing out of the feedback.")


def phasing_scope_option() -> Any:
    """What the phasing out scales: the whole feedback or its rigid part."""
    return option("all", "Phasing out: all (the whole state feedback, eq. 3.28) or rigid (only the feedback of "
                         "the rigid states, keeping the damping of the flexible ones).", choices=("all", "rigid"))


def phase_compensation_option() -> Any:
    """Whether the phasing-out factor scales the Coulomb compensation too (eq. 3.28, 5.21)."""
    return option(True, "Scale the Coulomb compensation by the phasing-out factor V/delta_m too (eq. 3.28, 5.21).",
                  negated="Do not phase out the Coulomb compensation with the feedback.")
