"""The scenarios inside rudder authority (issue 13, item 2): sized by the plant's demand, and
that demand is what feedback linearization with the exact model commands on the plant.

Known answers: the plant's inverse along the `inside` reference needs at most 32 % of the
realistic rudders' 0.4 rad and 3 % of their 2 rad/s, 69 % of the angle with the current at its
clip (the scenarios' descriptions state these); FL at lambda = 5 with the exact model, started
on the reference, commands in its steady window (one period of the reference, 16-32 s) the
demand's peaks to 2 % and never saturates.
"""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.guidance.demand import demand
from autopilot.guidance.reference import INSIDE_REFERENCE
from autopilot.study import cases, cosim
from link.description.coefficients import PAPER
from link.description.rudders import RUDDER_PRESETS
from link.description.scenarios import SCENARIOS

LIMIT, RATE = RUDDER_PRESETS["realistic"]["limit"], RUDDER_PRESETS["realistic"]["rate_limit"]
PERIOD = 2 * np.pi / INSIDE_REFERENCE.w_y


@pytest.mark.parametrize(("vc_e", "angle", "rate"), [(0.0, 0.32, 0.03), (0.025, 0.69, 0.03)])
def test_the_demand_is_the_stated_fraction_of_the_rudders(vc_e, angle, rate):
    got = demand(INSIDE_REFERENCE, PAPER, PERIOD, vc_e=vc_e).fraction(LIMIT, RATE)
    assert got == pytest.approx((angle, rate), abs=0.005)
    current = SCENARIOS["authority_current"].tables["plant"]["current"]
    assert current["v_max"] == 0.025 and SCENARIOS["authority"].tables["run"]["reference"] == "inside"


@pytest.mark.slow  # two periods of co-simulation: 5 s of CPU
def test_feedback_linearization_commands_the_demand_on_the_plant():
    tables = cases.case_tables(SCENARIOS["authority"], cases.CASES[0], 1e-3)
    rec = cosim.run(tables, 2 * PERIOD)[0]
    t = np.array(rec.t)
    steady = t >= PERIOD
    want = demand(INSIDE_REFERENCE, PAPER, PERIOD)
    for got, peak in ((rec.alpha_s_cmd, want.angle[0]), (rec.alpha_b_cmd, want.angle[1])):
        assert np.max(np.abs(np.array(got)[steady])) == pytest.approx(peak, rel=0.02)
    assert np.max(np.abs(rec.alpha_b_cmd)) < LIMIT  # never saturated: inside authority from the start
