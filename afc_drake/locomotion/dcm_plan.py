"""The CoP, DCM and CoM plan of a walk: the linear inverted pendulum over the footsteps.

Pure kernels (numpy only), world frame, xy. Symbols:
    c, cdot, cddot  CoM position, velocity, acceleration, m, m/s, m/s^2,
    p               CoP (= ZMP on flat ground), m,
    xi              divergent component of motion (DCM), ``xi = c + cdot / omega``, m,
    z0              constant CoM height above the ground (the soles' mean initial height), m,
    omega           ``sqrt(g / z0)``, 1/s; g = gravity, m/s^2.
The footsteps and their timing (T_end, the stance feet) are those of `footsteps`.

CoP, (W1) of docs/equations.md (`cop_knots`, `cop_reference`): piecewise linear in time through the knots: the initial CoP
(the initial CoM's ground projection, i.e. the feet's midpoint for a robot standing centred:
a robot at rest has its CoP under its CoM) while standing; linearly to the first stance foot's
centre (its sole frame's origin) during the initial double support; held there in single support;
linearly to the next stance foot during each double support; linearly to the final midpoint in
the final double support; held afterwards.

DCM and CoM, (W2)-(W3) (`dcm_plan`; Takenaka et al. 2009, Englsberger et al. 2015, "Three-dimensional bipedal
walking control based on divergent component of motion", IEEE T-RO). The linear inverted
pendulum ``cddot = omega^2 (c - p)`` splits into a stable and an unstable first-order part::

    dc/dt = -omega (c - xi),        dxi/dt = omega (xi - p).

On a knot segment [t_i, t_{i+1}] with ``p(t) = P_i + pdot_i (t - t_i)`` the exact solution that
ends at xi_{i+1} is::

    xi(t) = p(t) + pdot_i / omega + exp(omega (t - t_{i+1})) alpha_i,
    alpha_i = xi_{i+1} - P_{i+1} - pdot_i / omega,

computed backwards from the terminal condition ``xi(T_end) = p(T_end)`` (the robot comes to rest
over the final midpoint); every exponent is <= 0, so the recursion is well conditioned. The CoM
then follows, forwards from the initial CoM ``c(0) = c_0``, in closed form per segment::

    c(t)     = p(t) + (alpha_i / 2) exp(omega (t - t_{i+1})) + gamma_i exp(-omega (t - t_i)),
    gamma_i  = c_i - P_i - (alpha_i / 2) exp(-omega (t_{i+1} - t_i)),
    cdot(t)  = pdot_i + omega (alpha_i / 2) exp(omega (t - t_{i+1}))
               - omega gamma_i exp(-omega (t - t_i)),
    cddot(t) = omega^2 (c - p).

After T_end, p and xi stay at the final midpoint and c converges to it as ``exp(-omega t)``.
The plan starts from ``c(0) = c_0`` with ``cdot(0) = omega (xi(0) - c_0)``, not exactly at rest:
xi(0) already leads towards the first stance foot by about ``exp(-omega start_delay)`` times the
DCM's lead at the first weight shift (``~ |pdot| / omega``). With 1 s of standing, z0 = 0.8 m
and a 0.1 m shift in 1 s that is 0.83 mm of DCM and 2.9 mm/s of CoM velocity (the tests bound
them by 1 mm and omega x 1 mm = 3.5 mm/s); each second more of standing divides them by
exp(omega) ~ 33. The CoP starts under the CoM, so the initial CoM acceleration is zero. At T_end
the CoM still lags the DCM (14 mm for the defaults) and settles in the following seconds.
The CoM height is constant (initial CoM z), with zero vertical velocity and acceleration.
"""

import math

import numpy as np

from afc_drake.locomotion.footsteps import final_midpoint, sole_xy_yaw


def cop_knots(config, footsteps, left_sole_xy_yaw, right_sole_xy_yaw, initial_cop_xy=None):
    """Knots ``(times (M+1,), points (M+1, 2))`` of the piecewise-linear CoP reference (world, s,
    m), from time 0 to ``config.end_time_s``; see the module docstring. ``initial_cop_xy``: the
    CoP while standing; None = the feet's initial midpoint."""
    left, right = sole_xy_yaw(left_sole_xy_yaw), sole_xy_yaw(right_sole_xy_yaw)
    initial = (
        0.5 * (left[:2] + right[:2])
        if initial_cop_xy is None
        else np.asarray(initial_cop_xy, dtype=float).reshape(2)
    )
    first_stance = "right" if config.first_swing_foot == "left" else "left"
    stance = (left if first_stance == "left" else right)[:2]
    times, points = [0.0], [initial]
    if config.start_delay_s > 0.0:
        times.append(config.start_delay_s)
        points.append(initial)
    for step in footsteps:
        times += [step.liftoff_time_s, step.touchdown_time_s]
        points += [stance, stance]
        stance = step.xy  # the landed foot carries the weight after the double support
    times.append(config.end_time_s)
    points.append(final_midpoint(footsteps, left, right))
    return np.array(times), np.array(points, dtype=float)


def cop_reference(t: float, times, points) -> np.ndarray:
    """The CoP (xy, m) at time ``t``: linear interpolation of the knots, held outside them."""
    points = np.asarray(points, dtype=float)
    return np.array([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])])


class DcmPlan:
    """The DCM and CoM of the linear inverted pendulum over a piecewise-linear CoP (module
    docstring): ``xi`` by backward recursion from ``xi(T) = terminal_dcm_xy`` (default: the last
    CoP knot), ``c`` forwards from ``c(0) = initial_com_xy``, both exact (closed form).

    Attributes: ``times``, ``points`` (the CoP knots), ``omega``, ``dcm_knots`` (xi at the
    knots, (M+1, 2)), ``com_knots`` (c at the knots, (M+1, 2)).
    """

    def __init__(self, times, points, omega: float, initial_com_xy, terminal_dcm_xy=None):
        self.times = np.asarray(times, dtype=float)
        self.points = np.asarray(points, dtype=float)
        if self.times.ndim != 1 or self.points.shape != (self.times.size, 2):
            raise ValueError(f"CoP knots: times (n,) and points (n, 2), got {self.points.shape}")
        durations = np.diff(self.times)
        if not np.all(durations > 0.0):
            raise ValueError("CoP knot times must increase strictly")
        if not omega > 0.0:
            raise ValueError(f"omega must be > 0, got {omega}")
        self.omega = float(omega)
        w = self.omega
        self.slopes = np.diff(self.points, axis=0) / durations[:, None]  # pdot_i
        decay = np.exp(-w * durations)[:, None]  # exp(-omega (t_{i+1} - t_i))
        n = self.times.size
        self.dcm_knots = np.zeros((n, 2))
        self.dcm_knots[-1] = (
            self.points[-1] if terminal_dcm_xy is None else np.asarray(terminal_dcm_xy, float)
        )
        self.alphas = np.zeros((n - 1, 2))
        for i in range(n - 2, -1, -1):
            self.alphas[i] = self.dcm_knots[i + 1] - self.points[i + 1] - self.slopes[i] / w
            self.dcm_knots[i] = self.points[i] + self.slopes[i] / w + decay[i] * self.alphas[i]
        self.com_knots = np.zeros((n, 2))
        self.com_knots[0] = np.asarray(initial_com_xy, dtype=float).reshape(2)
        self.gammas = np.zeros((n - 1, 2))
        for i in range(n - 1):
            self.gammas[i] = self.com_knots[i] - self.points[i] - 0.5 * self.alphas[i] * decay[i]
            self.com_knots[i + 1] = (
                self.points[i + 1] + 0.5 * self.alphas[i] + self.gammas[i] * decay[i]
            )

    @property
    def end_time_s(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> tuple:
        """``(c, cdot, cddot, xi, p)`` at time ``t`` (each xy, world; m, m/s, m/s^2, m, m).
        Before 0: the state at 0. After the last knot p is held and the pendulum goes on (xi
        stays put for the default terminal DCM; c converges to it)."""
        w = self.omega
        t = max(float(t), float(self.times[0]))
        if t >= self.times[-1]:
            s = t - self.times[-1]
            p = self.points[-1].copy()
            lead = self.dcm_knots[-1] - p  # 0 for the default terminal condition
            grow, decay = math.exp(w * s), math.exp(-w * s)
            rest = self.com_knots[-1] - p - 0.5 * lead
            xi = p + grow * lead
            c = p + 0.5 * lead * grow + rest * decay
            cd = w * (0.5 * lead * grow - rest * decay)
            return c, cd, w**2 * (c - p), xi, p
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        p = self.points[i] + self.slopes[i] * (t - self.times[i])
        ahead = math.exp(w * (t - self.times[i + 1]))  # <= 1
        behind = math.exp(-w * (t - self.times[i]))  # <= 1
        xi = p + self.slopes[i] / w + ahead * self.alphas[i]
        c = p + 0.5 * self.alphas[i] * ahead + self.gammas[i] * behind
        cd = self.slopes[i] + w * (0.5 * self.alphas[i] * ahead - self.gammas[i] * behind)
        return c, cd, w**2 * (c - p), xi, p


def dcm_plan(times, points, omega: float, initial_com_xy, terminal_dcm_xy=None) -> DcmPlan:
    """The `DcmPlan` of the CoP knots ``(times, points)`` (e.g. `cop_knots`); see `DcmPlan`."""
    return DcmPlan(times, points, omega, initial_com_xy, terminal_dcm_xy)
