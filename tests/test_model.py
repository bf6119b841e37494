"""The coefficient type and the plant against known answers (docs/model.md sections 1-2)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from link.description.coefficients import PAPER, Coefficients, ModelError
from plant_sim.model.dynamics import DynamicsParams, f
from plant_sim.model.integrator import rk4_step
from plant_sim.model.params import CrossFlowDrag, Current, Drift, ParameterError, PlantParams, Rudders
from plant_sim.model.plant import Plant


def test_matrices_match_model_md():
    np.testing.assert_allclose(PAPER.mass_matrix(), [[0.0701, 0.00183012], [0.00183012, 0.00267]], atol=1e-8)
    np.testing.assert_allclose(PAPER.A(), [[-1.477640, -0.308261], [-1.867319, -1.268151]], atol=2e-6)
    np.testing.assert_allclose(PAPER.B(), [[0.227053, 0.145412], [-1.915930, 1.211191]], atol=2e-6)
    assert np.linalg.det(PAPER.B()) == pytest.approx(0.553603, abs=1e-6)
    assert np.linalg.cond(PAPER.B()) == pytest.approx(9.30, abs=0.01)


def test_open_loop_eigenvalues():
    eig = np.sort(np.linalg.eigvals(PAPER.A()).real)
    np.testing.assert_allclose(eig, [-2.13879, -0.607002], atol=1e-5)


@pytest.mark.parametrize("changes, match", [
    ({"m": -0.0358}, "mass m must be positive"),
    ({"I_z": 0.0}, "yaw inertia"),
    ({"N_delta_b": -0.0047}, "rudder matrix F .* is singular"),
    ({"Y_vdot": math.nan}, "Y_vdot must be a finite number"),
])
def test_nonsense_coefficients_refused(changes, match):
    with pytest.raises(ModelError, match=match):
        Coefficients(**{**PAPER.as_dict(), **changes})


@pytest.mark.parametrize("kwargs, match", [
    ({"dt": 0.0}, "control period dt"),
    ({"dt": -1e-3}, "control period dt"),
    ({"substeps": 0}, "substeps"),
    ({"u": -1.0}, "cruise speed"),
])
def test_nonsense_plant_params_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PlantParams(**kwargs)


def test_nonsense_rudders_refused():
    with pytest.raises(ParameterError, match="rudder limit"):
        Rudders(limit=-0.4)


def _rhs(p, u):
    return lambda t, x: f(t, x, u, p)


@pytest.mark.parametrize("drag", [None, CrossFlowDrag()])
def test_rk4_agrees_with_solve_ivp(drag):
    p = DynamicsParams.build(PAPER, 1.0, drag)
    u = (0.3, -0.2, 0.05, 0.1)
    x0 = [0.0, 0.0, 0.5, 0.1, -0.2]
    h, n = 1e-3, 2000
    x = x0
    for k in range(n):
        x = rk4_step(f, k * h, x, u, p, h)
    ref = solve_ivp(_rhs(p, u), (0.0, n * h), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x, ref.y[:, -1], rtol=0, atol=1e-10)


def test_zero_rudder_from_straight_running_stays_straight():
    plant = Plant(PlantParams(psi0=0.3, drag=CrossFlowDrag()))
    for _ in range(5000):
        plant.step((0.0, 0.0))
    s = plant.state()
    assert s.psi == pytest.approx(0.3, abs=1e-15)
    assert abs(s.v) < 1e-15 and abs(s.r) < 1e-15
    assert s.x_n == pytest.approx(5.0 * math.cos(0.3), abs=1e-10)
    assert s.y_e == pytest.approx(5.0 * math.sin(0.3), abs=1e-10)


def test_constant_current_drifts_the_vehicle_by_vc_t():
    vc, beta = 0.3, math.radians(60.0)
    plant = Plant(PlantParams(psi0=0.0, current=Current(mean=vc, beta_c=beta)))
    n = 3000
    for _ in range(n):
        plant.step((0.0, 0.0))
    t = n * plant.params.dt
    s = plant.state()
    assert s.x_n == pytest.approx(t + vc * math.cos(beta) * t, abs=1e-10)
    assert s.y_e == pytest.approx(vc * math.sin(beta) * t, abs=1e-10)
    assert abs(s.v) < 1e-15  # the water-relative sway is untouched by a uniform current


def test_gauss_markov_current_is_seeded_and_clipped():
    cfg = Current(mean=0.2, sigma=0.5, mu=0.5, v_min=0.0, v_max=0.4, seed=7)
    runs = []
    for _ in range(2):
        plant = Plant(PlantParams(current=cfg))
        speeds = []
        for _ in range(2000):
            plant.step((0.0, 0.0))
            speeds.append(plant.current.speed)
        runs.append(speeds)
    assert runs[0] == runs[1]
    assert min(runs[0]) >= 0.0 and max(runs[0]) <= 0.4
    assert np.std(runs[0]) > 0.01


def test_drift_ramps_the_true_coefficients():
    plant = Plant(PlantParams(drift=Drift(delta=0.3, ramp_time=2.0)))
    assert plant.true_coefficients(1.0).Y_v == pytest.approx(PAPER.Y_v * 1.15)
    assert plant.true_coefficients(5.0).N_r == pytest.approx(PAPER.N_r * 1.3)
    assert plant.true_coefficients(5.0).m == PAPER.m  # rigid-body terms do not drift


def test_rudder_actuator_limit_rate_and_lag():
    plant = Plant(PlantParams(dt=1e-3, rudders=Rudders(limit=0.4, rate_limit=2.0, full_scale=0.4)))
    plant.step((5.0, -5.0))
    assert plant.rudders.angles == pytest.approx([2.0e-3, -2.0e-3])  # rate-limited
    for _ in range(1000):
        plant.step((5.0, -5.0))
    assert plant.rudders.angles == pytest.approx([0.4, -0.4])  # limited
    lag = Plant(PlantParams(dt=1e-3, rudders=Rudders(time_constant=0.1)))
    for _ in range(100):  # one time constant
        lag.step((1.0, 0.0))
    assert lag.rudders.angles[0] == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)
