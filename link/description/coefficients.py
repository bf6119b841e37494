"""Hydrodynamic coefficients of the horizontal-plane model, eqs (3)-(4), prime system.

Values: the table of section IV-A of the paper as corrected in docs/model.md section 1 (the
printed table names two coefficients Y_r and writes Y_psi, N_psidot where added-mass terms
belong). The origin of the set is not verified: it is not the NPS AUV II set; its
magnitudes match the DSRV-class models of Healey's NPS notes.

Nondimensional (prime) units: v' = v/U, r' = r L/U, t' = t U/L, forces / (rho/2 L^2 U^2),
moments / (rho/2 L^3 U^2). With L = 1 m and U = 1 m/s the model coincides with SI.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np


class ModelError(ValueError):
    """A coefficient set that no vehicle can have (non-positive mass, singular matrices)."""


@dataclass(frozen=True, slots=True)
class Coefficients:
    """Eqs (3)-(4) coefficients, nondimensional. Frozen and validated on construction."""

    m: float = 0.0358  # mass
    I_z: float = 0.0022  # yaw moment of inertia
    x_G: float = 0.0014  # centre of gravity, longitudinal
    Y_vdot: float = -0.0343  # sway added mass
    Y_rdot: float = -0.00178
    N_vdot: float = -0.00178
    N_rdot: float = -0.00047  # yaw added inertia
    Y_v: float = -0.1070  # sway damping
    Y_r: float = 0.01187
    N_v: float = -0.00769
    N_r: float = -0.0039  # yaw damping
    Y_delta_s: float = 0.01241  # stern rudder, sway force
    Y_delta_b: float = 0.01241  # bow rudder, sway force
    N_delta_s: float = -0.0047  # stern rudder, yaw moment
    N_delta_b: float = 0.0035  # bow rudder, yaw moment

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ModelError(f"coefficient {f.name} must be a finite number, got {value!r}")
        if self.m <= 0:
            raise ModelError(f"mass m must be positive, got {self.m}")
        if self.I_z <= 0:
            raise ModelError(f"yaw inertia I_z must be positive, got {self.I_z}")
        m_mat = self.mass_matrix()
        if np.linalg.det(m_mat) <= 0 or np.any(np.linalg.eigvals(m_mat).real <= 0):
            raise ModelError(f"mass matrix M (with added mass) is not positive definite: {m_mat.tolist()}")
        f_mat = self.rudder_matrix()
        if np.linalg.cond(f_mat) > 1e8:
            raise ModelError(
                f"rudder matrix F = [[Y_delta_s, Y_delta_b], [N_delta_s, N_delta_b]] is singular "
                f"(det {np.linalg.det(f_mat):.3g}): the two rudders cannot set sway force and "
                "yaw moment independently"
            )

    def mass_matrix(self) -> np.ndarray:
        """M of docs/model.md section 2 (rigid body plus added mass)."""
        return np.array(
            [
                [self.m - self.Y_vdot, self.m * self.x_G - self.Y_rdot],
                [self.m * self.x_G - self.N_vdot, self.I_z - self.N_rdot],
            ]
        )

    def damping_matrix(self) -> np.ndarray:
        """D: the right-hand side of eqs (3)-(4) is D u [v, r]."""
        return np.array(
            [[self.Y_v, self.Y_r - self.m], [self.N_v, self.N_r - self.m * self.x_G]]
        )

    def rudder_matrix(self) -> np.ndarray:
        """F: the right-hand side of eqs (3)-(4) is F u^2 [alpha_s, alpha_b]."""
        return np.array([[self.Y_delta_s, self.Y_delta_b], [self.N_delta_s, self.N_delta_b]])

    def A(self) -> np.ndarray:
        """A = M^-1 D of eqs (10)-(11) (multiplied by u there)."""
        return np.linalg.solve(self.mass_matrix(), self.damping_matrix())

    def B(self) -> np.ndarray:
        """B = M^-1 F of eqs (10)-(11) (multiplied by u^2 there)."""
        return np.linalg.solve(self.mass_matrix(), self.rudder_matrix())

    def scaled(self, factor: float) -> Coefficients:
        """Every hydrodynamic coefficient times `factor` (rigid-body m, I_z, x_G kept).

        The "controller's model 30 % off" scenario uses factor 1.3 or 0.7.
        """
        rigid = {"m", "I_z", "x_G"}
        changes = {f.name: getattr(self, f.name) * factor for f in fields(self) if f.name not in rigid}
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> Coefficients:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            names = ", ".join(unknown)
            raise ModelError(f"unknown coefficient(s) {names}; known: {', '.join(sorted(known))}")
        return cls(**{k: float(v) for k, v in values.items()})


PAPER = Coefficients()
"""The paper's coefficient set (section IV-A, corrected)."""


def overridden(overrides: Mapping[str, float]) -> Coefficients:
    """The paper's coefficients with some replaced by name (ModelError names an unknown one):
    the table behind `--set` (the plant) and `--model-set` (the controller's model)."""
    return Coefficients.from_dict({**PAPER.as_dict(), **{k: float(v) for k, v in overrides.items()}})
