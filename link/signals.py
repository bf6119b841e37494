"""The signal vocabulary both sides share: one name per signal, with its unit and meaning.

The same name is a column of the autopilot's trace (`autopilot_trace.npz`), a column of the
vehicle's trace (`vehicle_trace.npz`), an entity path of the rerun recording and a key of
`summary.json`. A name means one thing everywhere: `alpha_s` is always the *actual* stern
rudder (as the vehicle reports it and its trace records it), `alpha_s_cmd` always the one the
autopilot *commanded*. Other recording entities (`p_hat/i`, `gamma/...`, `Y/...`, `V`,
`link/...`, `map/...`, `events`) are the controllers' and the link's own, not signals here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Signal:
    name: str
    unit: str
    meaning: str


T = "t"
X = "x"
Y = "y"
PSI = "psi"
V = "v"
R = "r"
Y_D = "y_d"
PSI_D = "psi_d"
E_Y = "e_y"
E_PSI = "e_psi"
ALPHA_S_CMD = "alpha_s_cmd"
ALPHA_B_CMD = "alpha_b_cmd"
ALPHA_S = "alpha_s"
ALPHA_B = "alpha_b"
VC_N = "vc_n"
VC_E = "vc_e"

SIGNALS: dict[str, Signal] = {s.name: s for s in (
    Signal(T, "s", "time: run time on the autopilot's side, the plant's model time on the vehicle's"),
    Signal(X, "m", "north position (NED)"),
    Signal(Y, "m", "east position (NED), the sway coordinate tracked"),
    Signal(PSI, "rad", "heading, clockwise from north"),
    Signal(V, "m/s", "sway speed, body right, over ground"),
    Signal(R, "rad/s", "yaw rate"),
    Signal(Y_D, "m", "reference east position"),
    Signal(PSI_D, "rad", "reference heading"),
    Signal(E_Y, "m", "sway error, measured minus desired: y - y_d"),
    Signal(E_PSI, "rad", "heading error, measured minus desired: psi - psi_d"),
    Signal(ALPHA_S_CMD, "rad", "stern rudder angle commanded by the autopilot"),
    Signal(ALPHA_B_CMD, "rad", "bow rudder angle commanded by the autopilot"),
    Signal(ALPHA_S, "rad", "actual stern rudder angle, as the vehicle reports it"),
    Signal(ALPHA_B, "rad", "actual bow rudder angle, as the vehicle reports it"),
    Signal(VC_N, "m/s", "ocean current, north component"),
    Signal(VC_E, "m/s", "ocean current, east component"),
)}
