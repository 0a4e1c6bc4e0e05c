"""LTI models: transfer functions, state space, poles/zeros as frequency and damping."""

from flexid.lti.models import Mode, StateSpace, TransferFunction, TransferMatrix, modes_with_stderr, roots_to_modes

__all__ = ["Mode", "StateSpace", "TransferFunction", "TransferMatrix", "modes_with_stderr", "roots_to_modes"]
