"""Controller design from identified models (pole placement, LQR, feedforward, friction compensation...)."""

# friction compensation (issue 6)
from flexid.control.friction_compensation import CoulombCompensation, coulomb_compensation  # noqa: E402

__all__ = ["CoulombCompensation", "coulomb_compensation"]
