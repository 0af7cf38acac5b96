"""The paper's reference trajectory: a periodic circle of the end-effector position.

One definition serves the generated C (evaluated on CasADi symbols) and the Python reference
loop (evaluated on floats with numpy): :func:`circle` takes the math library as an argument.
The generated loop takes the circle's values as run-time parameters: there the circle is a
:class:`SymbolicCircle`, each value a CasADi symbol; only whether it ramps is structure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PLANE_AXES = {
    "xy": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
    "yz": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    "xz": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}


@dataclass(frozen=True)
class Circle:
    """A circle of radius ``radius`` (m) about ``centre`` (m) in the plane spanned by ``a``, ``b``.

    The phase is φ(t) = ω ∫ρ with ω = 2π/period and ρ a quintic ramp from 0 to 1 over
    ``ramp_time`` (ρ, ρ' vanish at t = 0), so the start is at rest with zero acceleration.
    """

    centre: np.ndarray
    radius: float
    period: float
    ramp_time: float
    a: np.ndarray
    b: np.ndarray
    R_des: np.ndarray
    """Constant desired orientation (rotation matrix)."""

    @property
    def ramped(self) -> bool:
        """Whether the angular speed ramps up (``ramp_time`` > 0)."""
        return self.ramp_time != 0

    def start_point(self) -> np.ndarray:
        """Where the circle starts: centre + radius · a (m)."""
        return self.centre + self.radius * self.a


@dataclass(frozen=True)
class SymbolicCircle:
    """:class:`Circle` with its values as CasADi expressions (run-time parameters of generated code).

    Shapes: ``centre``, ``a``, ``b`` (3, 1) (m; dimensionless, orthonormal); ``radius`` (m),
    ``period`` (s), ``ramp_time`` (s) scalars; ``R_des`` (3, 3). ``ramp_time`` is ``None`` for
    a circle without ramp: that choice is structure, it removes the quintic from the expression.
    """

    centre: object
    radius: object
    period: object
    ramp_time: object | None
    a: object
    b: object
    R_des: object

    @property
    def ramped(self) -> bool:
        """Whether the angular speed ramps up (a ramp time is given)."""
        return self.ramp_time is not None


def phase(t, c: Circle, lib=np):
    """φ, φ̇, φ̈ (rad, rad/s, rad/s^2) at time t (s)."""
    omega = 2 * np.pi / c.period
    if not c.ramped:
        return omega * t, omega + 0 * t, 0 * t
    T = c.ramp_time
    u = lib.fmin(lib.fmax(t / T, 0), 1)
    ramp_integral = T * (2.5 * u**4 - 3 * u**5 + u**6) + lib.fmax(t - T, 0)
    rho = 10 * u**3 - 15 * u**4 + 6 * u**5
    rho_dot = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    return omega * ramp_integral, omega * rho, omega * rho_dot


def circle(t, c: Circle, lib=np):
    """Desired position, velocity, acceleration (m, m/s, m/s^2), each a 3-vector, at time t."""
    phi, phi_dot, phi_ddot = phase(t, c, lib)
    cos, sin = lib.cos(phi), lib.sin(phi)
    radial = c.a * cos + c.b * sin if lib is np else _vec(c.a) * cos + _vec(c.b) * sin
    tangent = -c.a * sin + c.b * cos if lib is np else -_vec(c.a) * sin + _vec(c.b) * cos
    centre = c.centre if lib is np else _vec(c.centre)
    p = centre + c.radius * radial
    v = c.radius * phi_dot * tangent
    acc = c.radius * (phi_ddot * tangent - phi_dot**2 * radial)
    return p, v, acc


def _vec(x):
    import casadi as ca

    if isinstance(x, (ca.SX, ca.MX)):  # a run-time parameter already
        return x
    return ca.DM(np.asarray(x, dtype=float))
