"""Orientation representations on SO(3) for lierl (a Rust core, ``lierl_orientation._core``).

Conventions
-----------
- Quaternions are unit quaternions in **(x, y, z, w)** order (scalar last; scipy's order), acting
  as the active rotation v -> q v q*. One rule for lengths, in every function: a quaternion (and a
  raw matrix or r6 column) is normalised before use, whatever its length (1e-300 and 1e300 alike,
  without overflow); only the exact zero, which has no direction, is the identity.
- Angles (tangent and euler values, tangent/euler/rm actions) are read up to 1e12 rad; beyond, where
  a float cannot tell one turn from the next, they are a ValueError naming the value.
- ``tangent`` (3): rotation vector (axis * angle); Log returns the short way, norm in [0, pi].
- ``matrix`` (9): rotation matrix, **row-major**.
- ``r6`` (6): the **first two columns** of the matrix, column 0 then column 1:
  ``[R00, R10, R20, R01, R11, R21]``.
- ``quat`` (4): x, y, z, w with the sign as it comes (double cover kept).
- ``quat_plus`` (4): flipped to w >= 0; ties at w = 0 broken by x, then y, then z >= 0.
- ``euler`` (3): **extrinsic x-y-z** angles (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll),
  i.e. scipy ``Rotation.from_euler('xyz', ...)`` (lowercase = extrinsic); produced with roll, yaw in
  [-pi, pi] and pitch in [-pi/2, pi/2]; at gimbal lock (pitch = +-pi/2) yaw is set to 0.
- ``observation=True`` selects the authors' observation encoding: tangent * sqrt(3)/pi, euler
  divided by (pi, pi/2, pi); the other representations are unchanged.
- Actions (``apply_action``) compose on the right, s' = s * dR, then the state moves along the
  geodesic towards s * dR by at most ``max_angle`` radians.

Every array function takes float32 or float64 arrays of shape (..., d) (any leading batch shape,
including none, and any memory layout: C or Fortran order, strided or negative-stride views are
read in their logical order) and returns a new array of the same leading shape and dtype (float32 only when
every array input is float32; the math runs in float64). Python sequences are converted to
float64. Bad input raises ValueError (wrong last dimension, unknown representation, NaN/inf
values, mismatched batch shapes, bad max_angle) or TypeError (a dtype other than float32/float64).
Batches of 1,024 items or more release the GIL while they compute.

Python API::

    size(repr) -> int
    action_size(repr) -> int
    to_quat(x, repr, observation=False)            # (..., size(repr)) -> (..., 4)
    from_quat(q, repr, observation=False)          # (..., 4) -> (..., size(repr))
    convert(x, src, dst, observation=False)        # (..., size(src)) -> (..., size(dst))
    exp(tau), log(q), compose(a, b), inverse(q), oplus(q, tau), ominus(q1, q2), distance(q1, q2)
    project(raw, repr)                             # (..., size(repr)) -> (..., size(repr))
    apply_action(q, action, action_repr, max_angle, tangent_scale=DEFAULT_TANGENT_SCALE,
                 action_mode="rel", quat_sign="continuous")   # ACTION_MODES, QUAT_SIGNS
    random_quat(n, seed)                           # (n, 4) float64
    job_identity(job_json, unhashed, optional)     # the id lierl gives a job file (one code for both)

Task A (direct orientation control) for n environments, stepped in one call (see its docstring)::

    batch = DirectOrientationBatch(n, state_repr, action_repr, max_angle, success_threshold,
                                   episode_steps, tangent_scale, seed=None, action_mode="rel",
                                   quat_sign="continuous")
    batch.reset(obs)                               # obs: float32 (3, n, d): observation, achieved, desired
    batch.step(actions, obs, rewards, dones, angles, terminal_obs, autoreset=True) -> copies reset
    batch.state, batch.goal (n, 4), batch.t (n,), batch.rng_state   # read as copies, assignable
"""

# The functions are the compiled ones, re-exported as they are: the binding converts arrays and
# errors itself, so a Python wrapper would only add per-call overhead.
from ._core import (
    ACTION_MODES,
    ACTION_REPRESENTATIONS,
    BUILD,
    DEFAULT_TANGENT_SCALE,
    QUAT_SIGNS,
    REPRESENTATIONS,
    DirectOrientationBatch,
    __version__,
    action_size,
    apply_action,
    compose,
    convert,
    distance,
    exp,
    from_quat,
    inverse,
    job_identity,
    log,
    ominus,
    oplus,
    project,
    random_quat,
    size,
    to_quat,
)

__all__ = [
    "ACTION_MODES",
    "ACTION_REPRESENTATIONS",
    "BUILD",
    "DEFAULT_TANGENT_SCALE",
    "QUAT_SIGNS",
    "REPRESENTATIONS",
    "DirectOrientationBatch",
    "__version__",
    "action_size",
    "apply_action",
    "compose",
    "convert",
    "distance",
    "exp",
    "from_quat",
    "inverse",
    "job_identity",
    "log",
    "ominus",
    "oplus",
    "project",
    "random_quat",
    "size",
    "to_quat",
]
