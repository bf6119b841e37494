"""Rudder saturation by scaling keeps the direction of the sway force and yaw moment."""

import numpy as np
import pytest

from autopilot.controllers.base import saturate
from link.description.coefficients import PAPER


@pytest.mark.parametrize("alpha", [(86.6, 142.7), (-3.0, 0.5), (0.2, -7.0), (0.41, 0.41)])
def test_scaled_command_keeps_the_force_direction(alpha):
    a_s, a_b, scaled = saturate(*alpha, limit=0.4)
    assert scaled and max(abs(a_s), abs(a_b)) == 0.4
    f_wanted, f_got = PAPER.B() @ alpha, PAPER.B() @ (a_s, a_b)
    cos = f_wanted @ f_got / (np.linalg.norm(f_wanted) * np.linalg.norm(f_got))
    assert cos == pytest.approx(1.0, abs=1e-12)


def test_clipping_each_rudder_would_turn_the_wrong_way():
    # Why scaling: the t = 0 command of the paper's task, clipped rudder by rudder, yaws the
    # vehicle the other way (rdot < 0 where the law asked for rdot > 0).
    alpha = np.array([86.61, 142.71])
    assert (PAPER.B() @ alpha)[1] > 0
    assert (PAPER.B() @ np.clip(alpha, -0.4, 0.4))[1] < 0


def test_within_the_limit_untouched():
    assert saturate(0.1, -0.3, 0.4) == (0.1, -0.3, False)
    assert saturate(50.0, 9.0, None) == (50.0, 9.0, False)
