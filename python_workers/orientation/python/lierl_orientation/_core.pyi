"""Type stub of the compiled core. Conventions: see the package docstring (quaternions (x, y, z, w);
Euler extrinsic xyz; r6 = first two matrix columns; matrix row-major; observation=True = the
authors' scaling, tangent * sqrt(3)/pi and euler / (pi, pi/2, pi)).

Array arguments are float32 or float64 numpy arrays of shape (..., d) (other inputs, e.g. lists, are
converted to float64; other dtypes raise TypeError); results have the same leading shape and are
float32 only when every array argument is float32.
"""

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
REPRESENTATIONS: tuple[str, ...]
ACTION_REPRESENTATIONS: tuple[str, ...]
DEFAULT_TANGENT_SCALE: float  # pi / sqrt(3), the authors' "rel" tangent action scale

def size(repr: str) -> int:
    """Values of one state/observation item: tangent 3, matrix 9, r6 6, quat 4, quat_plus 4, euler 3."""
def action_size(repr: str) -> int:
    """Raw action values of an action representation (the above, and rm 3)."""
def to_quat(x: ArrayLike, repr: str, observation: bool = False) -> NDArray[Any]:
    """Items of ``repr`` (..., size(repr)) -> unit quaternions (..., 4), (x, y, z, w)."""
def from_quat(q: ArrayLike, repr: str, observation: bool = False) -> NDArray[Any]:
    """Quaternions (..., 4), (x, y, z, w), normalised first -> items of ``repr``."""
def convert(x: ArrayLike, src: str, dst: str, observation: bool = False) -> NDArray[Any]:
    """Items of ``src`` -> items of ``dst`` (via the quaternion); ``observation`` applies to both."""
def exp(tau: ArrayLike) -> NDArray[Any]:
    """Exp: rotation vectors (..., 3) -> quaternions (..., 4), w >= 0 for norm <= pi."""
def log(q: ArrayLike) -> NDArray[Any]:
    """Log: quaternions (..., 4) -> rotation vectors (..., 3), the short way (norm in [0, pi])."""
def inverse(q: ArrayLike) -> NDArray[Any]:
    """Inverse rotations (..., 4): conjugate of the normalised quaternion."""
def compose(a: ArrayLike, b: ArrayLike) -> NDArray[Any]:
    """Item-wise a * b (apply b, then a); equal shapes (..., 4)."""
def oplus(q: ArrayLike, tau: ArrayLike) -> NDArray[Any]:
    """q * Exp(tau), tau in the body frame; q (..., 4), tau (..., 3)."""
def ominus(q1: ArrayLike, q2: ArrayLike) -> NDArray[Any]:
    """Log(q1^-1 * q2), (..., 3)."""
def distance(q1: ArrayLike, q2: ArrayLike) -> NDArray[Any]:
    """Rotation angle of q1^-1 * q2 in [0, pi], shape (...)."""
def project(raw: ArrayLike, repr: str) -> NDArray[Any]:
    """Raw outputs (..., size(repr)) -> nearest point of ``repr``'s manifold (idempotent)."""
def apply_action(
    q: ArrayLike,
    action: ArrayLike,
    action_repr: str,
    max_angle: float,
    tangent_scale: float = ...,
) -> NDArray[Any]:
    """New state quaternions (..., 4): s * dR (euler: angles added; rm: S^3 step), reached along
    the geodesic from s by at most ``max_angle`` radians (>= 0, inf = no limit)."""
def random_quat(n: int, seed: int) -> NDArray[np.float64]:
    """``n`` uniform random unit quaternions (n, 4), float64, reproducible from ``seed``."""
