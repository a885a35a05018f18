"""Control allocation with saturation priorities, in the manner of PX4's multirotor mixer.

Roll and pitch come first, collective thrust second, yaw last: when the motors saturate, yaw
authority is given up before attitude, and thrust is shifted (within its range) to keep the
attitude torques whole.
"""

from __future__ import annotations

from numba import njit

from sitl.vehicle import Row4

Mixer = tuple[Row4, Row4, Row4, Row4]


@njit(cache=True)
def mix(mixer: Mixer, tau_x: float, tau_y: float, tau_z: float,
        thrust: float) -> tuple[float, float, float, float]:
    """Rotor thrust fractions in [0, 1] for torques (N m) and collective thrust (N)."""
    rp0 = mixer[0][0] * tau_x + mixer[0][1] * tau_y
    rp1 = mixer[1][0] * tau_x + mixer[1][1] * tau_y
    rp2 = mixer[2][0] * tau_x + mixer[2][1] * tau_y
    rp3 = mixer[3][0] * tau_x + mixer[3][1] * tau_y
    hi = max(rp0, rp1, rp2, rp3)
    lo = min(rp0, rp1, rp2, rp3)
    spread = hi - lo
    if spread > 1.0:  # even at any thrust the torques do not fit: scale them down together
        s = 1.0 / spread
        rp0 *= s
        rp1 *= s
        rp2 *= s
        rp3 *= s
        hi *= s
        lo *= s
    t0 = mixer[0][3] * thrust
    t1 = mixer[1][3] * thrust
    t2 = mixer[2][3] * thrust
    t3 = mixer[3][3] * thrust
    u0, u1, u2, u3 = t0 + rp0, t1 + rp1, t2 + rp2, t3 + rp3
    top = max(u0, u1, u2, u3)
    bottom = min(u0, u1, u2, u3)
    shift = 0.0
    if top > 1.0:
        shift = 1.0 - top
    elif bottom < 0.0:
        shift = -bottom
    u0 += shift
    u1 += shift
    u2 += shift
    u3 += shift
    # Yaw last: the largest share k in [0, 1] of the yaw demand that keeps every rotor in range.
    y0 = mixer[0][2] * tau_z
    y1 = mixer[1][2] * tau_z
    y2 = mixer[2][2] * tau_z
    y3 = mixer[3][2] * tau_z
    k = 1.0
    k = _yaw_room(u0, y0, k)
    k = _yaw_room(u1, y1, k)
    k = _yaw_room(u2, y2, k)
    k = _yaw_room(u3, y3, k)
    return (
        min(1.0, max(0.0, u0 + k * y0)),
        min(1.0, max(0.0, u1 + k * y1)),
        min(1.0, max(0.0, u2 + k * y2)),
        min(1.0, max(0.0, u3 + k * y3)),
    )


@njit(cache=True, inline="always")
def _yaw_room(u: float, y: float, k: float) -> float:
    if y > 1e-12:
        return min(k, max(0.0, (1.0 - u) / y))
    if y < -1e-12:
        return min(k, max(0.0, u / -y))
    return k
