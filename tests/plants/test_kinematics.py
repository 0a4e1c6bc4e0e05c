"""The one planar two-link inverse kinematics (``flexid.plants.kinematics``)."""

from __future__ import annotations

import numpy as np
import pytest

from flexid.errors import OptionError
from flexid.plants.kinematics import planar_inverse_kinematics

L1, L2 = 0.325, 0.275   # Farah's SCARA (L2 printed as "L1 = 275.019 mm", erratum)


@pytest.mark.parametrize("elbow", [1, -1])
def test_round_trip_through_the_forward_kinematics(elbow):
    rng = np.random.default_rng(2)
    q1 = rng.uniform(-np.pi, np.pi, 200)
    q2 = elbow * rng.uniform(0.05, np.pi - 0.05, 200)
    x = L1 * np.cos(q1) + L2 * np.cos(q1 + q2)
    y = L1 * np.sin(q1) + L2 * np.sin(q1 + q2)
    a1, a2 = planar_inverse_kinematics(x, y, L1, L2, elbow=elbow, who="t")
    np.testing.assert_allclose(a2, q2, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (a1 - q1))), 0.0, atol=1e-9)


def test_out_of_reach_and_bad_elbow_are_refused_naming_the_caller():
    with pytest.raises(OptionError, match=r"task 'x': tip point \(0\.7000, 0\.0000\) m at distance 0\.7000 m is out "
                                          r"of reach, outside the workspace \[0\.0500, 0\.6000\] m"):
        planar_inverse_kinematics(np.array([0.3, 0.7]), np.array([0.0, 0.0]), L1, L2, elbow=1, who="task 'x'")
    with pytest.raises(OptionError, match="scara: elbow must be 1 or -1 \\(the sign of q2\\), got 0"):
        planar_inverse_kinematics(0.3, 0.1, L1, L2, elbow=0, who="scara")
