"""The EKF's packed states, defined once: the nominal state, the error state, the block's context.

`BLOCKS` lists the filter's state, one entry per block: its field of `EkfNominal` (a per-sole
field is a tuple indexed by the sole), its name in the error state and its kind, a vector (3 in
both) or a rotation (9 numbers of the matrix, row by row, in the nominal state; 3 of the local
error ``R = R_hat Exp(dtheta)`` in the error state). The offsets of both packed vectors, the
``ERR_*`` slices, `ERROR_NAMES`, the integer offsets the kernels index with (``X_*``: nominal,
``E_*``: error) and `pack_nominal` / `unpack_nominal` all derive from it. Adding a state is an
entry here and a field of `EkfNominal` (plus its physics: prediction, Jacobians, noise).

The packed nominal vector keeps rotation matrices (no quaternion conversions per tick; products
of rotations stay orthonormal to rounding, which grows only as the square root of the number of
ticks).

The LeafSystem's other discrete states: the last valid samples (`sample_offsets`) and the status
(``STATUS_*`` indices); sets of soles are bit masks (`SOLE_BIT`, `sole_mask`, `sole_flags`).
"""

from dataclasses import dataclass

import numpy as np

from afc_drake.jit import kernel
from afc_drake.kinematics.contact_state import NUM_SOLES

#: The soles, in the description's ``feet`` order.
SOLE_NAMES = ("left", "right")
assert len(SOLE_NAMES) == NUM_SOLES

VECTOR, ROTATION = "vector", "rotation"
#: (nominal size, error size) of each kind of block.
_SIZES = {VECTOR: (3, 3), ROTATION: (9, 3)}


@dataclass(frozen=True)
class Block:
    """One block of the state: where it sits in the packed nominal (``x``) and error (``e``) vectors."""

    nominal: str  # the field of `EkfNominal`
    sole: int | None  # index into that field's per-sole tuple; None for a field of its own
    error: str  # its name in the error state (the prefix of its `ERROR_NAMES`)
    kind: str  # VECTOR or ROTATION
    x: int  # offset in the packed nominal state
    e: int  # offset in the error state

    @property
    def x_slice(self) -> slice:
        return slice(self.x, self.x + _SIZES[self.kind][0])

    @property
    def e_slice(self) -> slice:
        return slice(self.e, self.e + _SIZES[self.kind][1])


def _blocks(spec) -> tuple[Block, ...]:
    blocks, x, e = [], 0, 0
    for nominal, sole, error, kind in spec:
        blocks.append(Block(nominal, sole, error, kind, x, e))
        x, e = x + _SIZES[kind][0], e + _SIZES[kind][1]
    return tuple(blocks)


#: The filter's state, in the order of both packed vectors (docs/equations.md, (E1)-(E8)).
BLOCKS = _blocks(
    [("p_WI", None, "p", VECTOR), ("v_WI", None, "v", VECTOR), ("R_WB", None, "theta", ROTATION)]
    + [entry for k, side in enumerate(SOLE_NAMES)
       for entry in (("p_WS", k, f"p_{side}", VECTOR), ("R_WS", k, f"theta_{side}", ROTATION))]
    + [("b_a", None, "b_a", VECTOR), ("b_g", None, "b_g", VECTOR)]
)
#: The blocks by their error-state name.
BLOCK = {b.error: b for b in BLOCKS}
#: Length of the packed nominal state vector (the context's) and of the error state.
NOMINAL_DIM = BLOCKS[-1].x_slice.stop
ERROR_DIM = BLOCKS[-1].e_slice.stop
#: Names of the error-state elements (the order of `covariance_diagonal`).
ERROR_NAMES = tuple(f"{b.error}_{axis}" for b in BLOCKS for axis in "xyz")
assert len(ERROR_NAMES) == ERROR_DIM

#: Error-state slices.
ERR_P, ERR_V, ERR_THETA = BLOCK["p"].e_slice, BLOCK["v"].e_slice, BLOCK["theta"].e_slice
ERR_SOLE_P = tuple(BLOCK[f"p_{side}"].e_slice for side in SOLE_NAMES)
ERR_SOLE_THETA = tuple(BLOCK[f"theta_{side}"].e_slice for side in SOLE_NAMES)
ERR_BA, ERR_BG = BLOCK["b_a"].e_slice, BLOCK["b_g"].e_slice

# Integer offsets for the kernels (numba freezes them as constants): X_* into the packed nominal
# state, E_* into the error state; per sole, tuples indexed by the sole.
X_P, X_V, X_R = BLOCK["p"].x, BLOCK["v"].x, BLOCK["theta"].x
X_BA, X_BG = BLOCK["b_a"].x, BLOCK["b_g"].x
X_SOLE_P = tuple(BLOCK[f"p_{side}"].x for side in SOLE_NAMES)
X_SOLE_R = tuple(BLOCK[f"theta_{side}"].x for side in SOLE_NAMES)
E_P, E_V, E_THETA = BLOCK["p"].e, BLOCK["v"].e, BLOCK["theta"].e
E_BA, E_BG = BLOCK["b_a"].e, BLOCK["b_g"].e
E_SOLE_P = tuple(BLOCK[f"p_{side}"].e for side in SOLE_NAMES)
E_SOLE_THETA = tuple(BLOCK[f"theta_{side}"].e for side in SOLE_NAMES)
#: A sole's 6 error states, ``[dp_S, dtheta_S]``, are contiguous from ``E_SOLE_P[k]`` (the
#: touch-down re-anchor of (E7) writes them as one block).
SOLE_ERROR_DIM = 6
assert all(t == p + 3 for p, t in zip(E_SOLE_P, E_SOLE_THETA))
#: ``(x offset, e offset)`` of every vector block and of every rotation block (the retraction).
VECTOR_BLOCKS = tuple((b.x, b.e) for b in BLOCKS if b.kind == VECTOR)
ROTATION_BLOCKS = tuple((b.x, b.e) for b in BLOCKS if b.kind == ROTATION)

#: Rows of the kinematic measurement (E4), (E5) per sole: position (3) then rotation vector (3).
MEAS_P, MEAS_THETA, MEAS_DIM = 0, 3, 6


@dataclass(frozen=True)
class EkfNominal:
    """The filter's nominal state (docs/equations.md, (E1)-(E8)); arrays are not to be mutated.

    ``p_WI``, ``v_WI``: the IMU origin's position and velocity (world, m, m/s); ``R_WB``: the base
    orientation; ``p_WS``, ``R_WS``: each sole's pose (world, tuples in `SOLE_NAMES` order);
    ``b_a``, ``b_g``: the accelerometer and gyro biases (IMU frame, m/s^2, rad/s).
    """

    p_WI: np.ndarray
    v_WI: np.ndarray
    R_WB: np.ndarray
    p_WS: tuple[np.ndarray, ...]
    R_WS: tuple[np.ndarray, ...]
    b_a: np.ndarray
    b_g: np.ndarray


def pack_nominal(x: EkfNominal) -> np.ndarray:
    """`EkfNominal` -> the packed vector kept in the context (`NOMINAL_DIM`)."""
    vec = np.empty(NOMINAL_DIM)
    for b in BLOCKS:
        value = getattr(x, b.nominal)
        vec[b.x_slice] = np.ravel(value if b.sole is None else value[b.sole])
    return vec


def unpack_nominal(vec: np.ndarray) -> EkfNominal:
    """Inverse of `pack_nominal`."""
    vec = np.array(vec, dtype=float)  # one private copy; the fields are views of it
    fields = {}
    for b in BLOCKS:
        view = vec[b.x_slice].reshape(3, 3) if b.kind == ROTATION else vec[b.x_slice]
        if b.sole is None:
            fields[b.nominal] = view
        else:
            fields.setdefault(b.nominal, [None] * NUM_SOLES)[b.sole] = view
    return EkfNominal(**{name: tuple(v) if isinstance(v, list) else v for name, v in fields.items()})


# --------------------------------------------------------------------------------------------
# The LeafSystem's other discrete states.
# --------------------------------------------------------------------------------------------

#: Status vector: [initialised (0/1), rejected tick count, the mask of the anchored soles (E7),
#: the count of (E8) outliers]. Floats (a Drake discrete state); the mask holds a small integer.
STATUS_INITIALISED, STATUS_REJECTED, STATUS_ANCHORED, STATUS_OUTLIERS = 0, 1, 2, 3
STATUS_DIM = 4

#: Bit of each sole in a mask of soles (contact, anchored, measured, outliers): ``2 c_L + c_R``.
SOLE_BIT = (2, 1)
#: The mask of every sole (double support), and the number of masks.
ALL_SOLES = sum(SOLE_BIT)
NUM_MASKS = 2**NUM_SOLES


def sole_mask(flags) -> int:
    """The mask of the soles whose entry of ``flags`` (one per sole) is true."""
    return sum(bit for bit, flag in zip(SOLE_BIT, flags) if flag)


def sole_flags(mask: int) -> tuple[bool, ...]:
    """Inverse of `sole_mask`: one bool per sole."""
    return tuple(bool(mask & bit) for bit in SOLE_BIT)


#: IMU samples in the samples vector: omega_I (3), then f_I (3).
IMU_SAMPLE_DIM = 6


@kernel
def sample_offsets(n):
    """Offsets ``(q_j, qdot_j, omega_I, f_I, end)`` in the vector of the last valid samples of
    ``n`` joints: ``[q_j (n), qdot_j (n), omega_I (3), f_I (3)]``."""
    return 0, n, 2 * n, 2 * n + 3, 2 * n + IMU_SAMPLE_DIM
