"""The model's upper body (its floating-base body): mass errors, and a base body changed in
closed form.

The controller's model may differ from the robot in its masses (``controller.mass_error``,
`scale_body_masses`) and, above all, in its upper body, which the model adaptation re-estimates
online (`afc_drake.adaptation`). Each term of the model is linear in one body's inertia, and the
base body is the root of the tree (in no joint's subtree), so a changed base body changes the
mass matrix's base block, the base rows of ``h``, the total mass, the CoM and its Jacobian by
closed-form differences (`base_body_share`, `change_upper_body`) without touching the plant
context's caches. `UpperBodyAnchor` keeps the squat's start where the robot stood when the
upper body is re-estimated.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, SpatialInertia

from afc_drake.jit import floats, kernel
from afc_drake.numerics.small_linalg import cross3, skew


def scale_body_masses(plant: MultibodyPlant, plant_context, scale: float) -> None:
    """Multiplies the mass of every body of ``plant`` in ``plant_context`` by ``scale``.

    A controller-model error: call it with ``1 + mass_error``. Drake keeps each body's unit
    inertia, so its rotational inertia scales with the mass.
    """
    if not scale > 0.0:
        raise ValueError(f"mass scale must be > 0, got {scale}")
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        if body.index() == plant.world_body().index():
            continue
        body.SetMass(plant_context, body.get_mass(plant_context) * scale)


def _bodies(body_or_bodies) -> tuple:
    return tuple(body_or_bodies) if isinstance(body_or_bodies, (tuple, list)) else (body_or_bodies,)


def composite_spatial_inertia(body_or_bodies, plant_context) -> SpatialInertia:
    """The spatial inertia of one body, or of rigidly welded bodies taken as one (the first
    body's frame: about its origin, in its axes; `afc_drake.robot.models.base_bodies`), in
    ``plant_context``. Massless bodies add nothing; a single massive first body is returned as is."""
    bodies = _bodies(body_or_bodies)
    base = bodies[0]
    M = base.CalcSpatialInertiaInBodyFrame(plant_context)
    others = [b for b in bodies[1:] if b.get_mass(plant_context) > 0.0]
    if not others:
        return M
    X_WA = base.EvalPoseInWorld(plant_context)
    total = M if M.get_mass() > 0.0 else None
    for body in others:
        X_AB = X_WA.InvertAndCompose(body.EvalPoseInWorld(plant_context))
        M_B = body.CalcSpatialInertiaInBodyFrame(plant_context).ReExpress(X_AB.rotation()).Shift(-X_AB.translation())
        if total is None:
            total = M_B
        else:
            total += M_B
    return total


def body_mass_and_com(body, plant_context) -> tuple[float, np.ndarray]:
    """``(mass kg, p_BoBcm m in the body frame)`` of ``body`` (or of welded bodies taken as one,
    `composite_spatial_inertia`) in ``plant_context``."""
    M = composite_spatial_inertia(body, plant_context)
    return float(M.get_mass()), np.array(M.get_com())


def central_unit_inertia(body, plant_context):
    """``body``'s (or welded bodies', `composite_spatial_inertia`) rotational inertia about its CoM
    per kg (its shape), in ``plant_context``."""
    M = composite_spatial_inertia(body, plant_context)
    return M.Shift(M.get_com()).get_unit_inertia()


def set_body_mass_and_com(body, plant_context, mass_kg: float, com_m, unit_inertia=None) -> None:
    """Gives ``body`` (in ``plant_context``) the mass ``mass_kg`` and the CoM ``com_m`` (body
    frame), its rotational inertia about the CoM scaled with the mass (its shape kept:
    ``unit_inertia``, `central_unit_inertia` of the body as it is when not given).

    Welded bodies taken as one (a tuple, the first one's frame): the first body carries the whole
    composite and the others none (rigidly welded, the dynamics are the same)."""
    bodies = _bodies(body)
    if not (np.isfinite(mass_kg) and mass_kg > 0.0) or not np.isfinite(com_m).all():
        names = "+".join(b.name() for b in bodies)
        raise ValueError(f"{names}: mass must be > 0 and the CoM finite, got {mass_kg}, {com_m}")
    G = central_unit_inertia(bodies, plant_context) if unit_inertia is None else unit_inertia
    bodies[0].SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia.MakeFromCentralInertia(
        float(mass_kg), np.asarray(com_m, dtype=float), G * float(mass_kg)))
    for other in bodies[1:]:
        if other.get_mass(plant_context) > 0.0:
            other.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia.Zero())


@kernel
def base_body_share(R_WB, w_WB, gravity_W, mass_kg, com_B, unit_inertia_B):
    """The floating-base body's own share of the model's terms, for the mass ``mass_kg``, the
    CoM ``com_B`` (base frame) and the rotational inertia ``mass_kg * unit_inertia_B`` about the
    CoM, at the base orientation ``R_WB`` and angular velocity ``w_WB`` (world). With
    ``c = R_WB com_B`` and ``I = m R G R^T``, in Drake's ``[w; v_Bo]`` base coordinates:

    - the mass matrix's base block, ``[[I - m [c]x^2, m [c]x], [-m [c]x, m 1]]`` (its spatial
      inertia about Bo, world);
    - the base rows of ``h = C v - tau_g``, ``f = m (w x (w x c) - g)``, ``n = w x I w + c x f``
      (Newton-Euler about the CoM, moved to Bo);
    - ``m`` times its CoM Jacobian's base columns, ``m [-[c]x, 1]``; ``m`` times its CoM bias
      acceleration, ``m w x (w x c)``; its first moment about Bo, ``m c``.

    The base body is the root of the tree, in no joint's subtree: it enters the base block of
    ``M`` and the base rows of ``h`` only. Returns ``(M_bb, h_b, m J_cm_b, m a_cm_bias, m c)``."""
    # Written out: at 3 x 3, BLAS calls and temporaries cost more than the arithmetic.
    c = np.zeros(3)
    for i in range(3):
        for k in range(3):
            c[i] += R_WB[i, k] * com_B[k]
    C = skew(c)
    RG = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                RG[i, j] += R_WB[i, k] * unit_inertia_B[k, j]
    M_bb = np.zeros((6, 6))
    J_m = np.zeros((3, 6))
    Iw = np.zeros(3)
    for i in range(3):
        for j in range(3):
            inertia_ij = 0.0
            for k in range(3):
                inertia_ij += RG[i, k] * R_WB[j, k]
            M_bb[i, j] = mass_kg * (inertia_ij - (C[i, 0] * C[0, j] + C[i, 1] * C[1, j] + C[i, 2] * C[2, j]))
            M_bb[i, 3 + j] = mass_kg * C[i, j]
            M_bb[3 + i, j] = -mass_kg * C[i, j]
            J_m[i, j] = -mass_kg * C[i, j]
            Iw[i] += mass_kg * inertia_ij * w_WB[j]
        M_bb[3 + i, 3 + i] = mass_kg
        J_m[i, 3 + i] = mass_kg
    bias = cross3(w_WB, cross3(w_WB, c))
    h_b = np.zeros(6)
    for i in range(3):
        h_b[3 + i] = mass_kg * (bias[i] - gravity_W[i])
    h_b[0:3] = cross3(w_WB, Iw) + cross3(c, h_b[3:6])
    return M_bb, h_b, J_m, mass_kg * bias, mass_kg * c


@kernel
def change_upper_body(M, h, mass_kg, com_position_m, J_com, com_bias, p_WBo, R_WB, w_WB, gravity_W,
                      built, new, unit_inertia_B):
    """The model's ``(M, h, total mass, CoM, J_com, Jdot_com v)``, evaluated with its base body
    as ``built`` (``[m; p_BoBcm]``, kg and m in the base frame), re-evaluated with the base body
    ``new`` instead: each term is linear in the body's inertia, so the new one is the old one
    plus the difference of the two bodies' `base_body_share` (exact, no approximation). The
    rotational inertia about the CoM scales with the mass (its shape ``unit_inertia_B`` kept), as
    `set_body_mass_and_com` sets it."""
    M_0, h_0, J_0, a_0, s_0 = base_body_share(R_WB, w_WB, gravity_W, built[0], built[1:4].copy(), unit_inertia_B)
    M_1, h_1, J_1, a_1, s_1 = base_body_share(R_WB, w_WB, gravity_W, new[0], new[1:4].copy(), unit_inertia_B)
    M = M.copy()
    h = h.copy()
    M[0:6, 0:6] += M_1 - M_0
    h[0:6] += h_1 - h_0
    mass = mass_kg + new[0] - built[0]
    com = (mass_kg * com_position_m + s_1 - s_0 + (new[0] - built[0]) * p_WBo) / mass
    J = J_com * (mass_kg / mass)
    J[:, 0:6] += (J_1 - J_0) / mass
    bias = (mass_kg * com_bias + a_1 - a_0) / mass
    return M, h, mass, com, J, bias


@kernel
def _anchor_com(rest_first_moment, rest_mass, p_B, R_B, upper_body):
    """`UpperBodyAnchor.com_m`: ``(s + m (p_B + R_B p)) / (M_rest + m)``."""
    m = upper_body[0]
    out = np.empty(3)
    for i in range(3):
        out[i] = (rest_first_moment[i] + m * (p_B[i] + R_B[i, 0] * upper_body[1] + R_B[i, 1] * upper_body[2]
                                              + R_B[i, 2] * upper_body[3])) / (rest_mass + m)
    return out


@dataclass(frozen=True)
class UpperBodyAnchor:
    """The model's CoM at one pose (relative to the soles' midpoint, world axes) as a function
    of its upper body (the base body) alone: the other bodies are where that pose puts them, so

        c(m, p) = (s + m (p_B + R_B p)) / (M_rest + m)

    with ``s`` their first moment and ``M_rest`` their mass, ``p_B``, ``R_B`` the base's pose and
    ``p`` its CoM in its own frame. The squat reference is this CoM plus the profile: when the
    model adaptation re-estimates the upper body, the robot stays where it stood instead of
    moving by the change of its own model (`ComReference`'s ``upper_body_parameters``).
    """

    rest_mass_kg: float
    rest_first_moment_kgm: np.ndarray
    base_position_m: np.ndarray
    base_rotation: np.ndarray
    #: The upper body the model was built with, ``[m; p]`` (kg, m).
    built_upper_body: np.ndarray

    def com_m(self, upper_body) -> np.ndarray:
        """``c(m, p)`` for ``upper_body = [m; p]`` (kg; m, base frame)."""
        return _anchor_com(self.rest_first_moment_kgm, float(self.rest_mass_kg), self.base_position_m,
                           self.base_rotation, floats(upper_body))

    def shift_m(self, upper_body) -> np.ndarray:
        """How far the CoM at this pose moves from the built model's when its upper body is
        ``upper_body`` (m)."""
        return self.com_m(upper_body) - self.built_com_m

    @cached_property
    def built_com_m(self) -> np.ndarray:
        """``c`` of the built model's upper body (computed once, not every tick)."""
        return self.com_m(self.built_upper_body)


@dataclass(frozen=True)
class UpperBodyChange:
    """The model's base body as its plant context holds it (``built``) and as the model is to be
    evaluated (``new``), each ``[m (kg); p_BoBcm (3, m, base frame)]``, with the body's rotational
    inertia about its CoM per kg (``unit_inertia``, 3 x 3, base frame), the same for both
    (`compute_task_kinematics`'s ``upper_body``)."""

    built: np.ndarray
    new: np.ndarray
    unit_inertia: np.ndarray
