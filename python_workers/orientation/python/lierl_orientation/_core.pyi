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
ACTION_MODES: tuple[str, ...]  # the authors' action modes: "rel", "rel_scale", "abs"
QUAT_SIGNS: tuple[str, ...]  # "continuous" (lierl's), "sign_preserving" (the authors')
DEFAULT_TANGENT_SCALE: float  # pi / sqrt(3), the authors' "rel" tangent action scale
BUILD: dict  # what the wheel was built from: git_commit, git_dirty, source_tree (git tree of python_workers/orientation)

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
    action_mode: str = "rel",
    quat_sign: str = "continuous",
) -> NDArray[Any]:
    """New state quaternions (..., 4): s * dR (euler: angles added; rm: S^3 step), reached along
    the geodesic from s by at most ``max_angle`` radians (>= 0, inf = no limit). ``action_mode``
    is one of ACTION_MODES (the authors' "rel", "rel_scale", "abs"), ``quat_sign`` one of
    QUAT_SIGNS ("continuous": s' in s's hemisphere; "sign_preserving": the authors' s * delta**f)."""
def random_quat(n: int, seed: int) -> NDArray[np.float64]:
    """``n`` uniform random unit quaternions (n, 4), float64, reproducible from ``seed``."""

RngState = tuple[tuple[int, int, int, int], float | None]

class DirectOrientationBatch:
    """Task A (direct orientation control) for ``n`` environments, stepped in one call.

    States and goals are unit quaternions (x, y, z, w), at the identity until ``reset``.
    Observation buffers are float32 arrays of shape (3, n, d), d = size(state_repr): observation,
    achieved_goal (both the current orientation) and desired_goal (the goal), in the authors'
    observation encoding, clipped to +-observation_bound (sqrt(3) for tangent, else 1). The reward
    is 0 when the geodesic angle to the goal is <= success_threshold, else -1; a copy is done
    (truncated, never terminated) at its episode_steps-th step. Autoreset draws a new uniform
    state, then goal, per finished copy in copy order. ``seed=None`` seeds from the OS.
    """

    def __init__(
        self,
        n: int,
        state_repr: str = "tangent",
        action_repr: str = "tangent",
        max_angle: float = ...,  # 0.1 * pi
        success_threshold: float = 0.1,
        episode_steps: int = 50,
        tangent_scale: float = ...,  # pi / sqrt(3)
        seed: int | None = None,
        action_mode: str = "rel",
        quat_sign: str = "continuous",
    ) -> None: ...
    def __len__(self) -> int: ...
    @property
    def state_repr(self) -> str: ...
    @property
    def action_repr(self) -> str: ...
    @property
    def max_angle(self) -> float: ...
    @property
    def success_threshold(self) -> float: ...
    @property
    def episode_steps(self) -> int: ...
    @property
    def tangent_scale(self) -> float: ...
    @property
    def action_mode(self) -> str: ...
    @property
    def quat_sign(self) -> str: ...
    @property
    def observation_bound(self) -> float: ...
    def seed(self, seed: int | None = None) -> None:
        """Restart the generator (states, goals and counters stay)."""
    def reset(self, observations: NDArray[np.float32]) -> None:
        """New uniform state and goal in every copy, counters to 0; writes the first observations."""
    def observe(self, observations: NDArray[np.float32]) -> None:
        """Writes the current observations."""
    def step(
        self,
        actions: NDArray[np.float32] | NDArray[np.float64],
        observations: NDArray[np.float32],
        rewards: NDArray[np.float32],
        dones: NDArray[np.bool_],
        angles: NDArray[np.float64],
        terminal_observations: NDArray[np.float32],
        autoreset: bool = True,
    ) -> int:
        """One step of every copy with actions (n, action_size(action_repr)); returns how many were
        reset. rewards, dones, angles (n,) are the step's, before any reset; observations are after
        it; terminal_observations gets, in the rows of the copies reset, their final observation.
        Without ``autoreset`` done copies stay and their counters go on. Nothing changes on error."""
    @property
    def state(self) -> NDArray[np.float64]:
        """(n, 4) current orientations, a copy; assignable (stored bit for bit)."""
    @state.setter
    def state(self, value: ArrayLike) -> None: ...
    @property
    def goal(self) -> NDArray[np.float64]:
        """(n, 4) goals, a copy; assignable."""
    @goal.setter
    def goal(self, value: ArrayLike) -> None: ...
    @property
    def t(self) -> NDArray[np.int64]:
        """(n,) steps taken in the current episode, a copy; assignable."""
    @t.setter
    def t(self, value: ArrayLike) -> None: ...
    @property
    def rng_state(self) -> RngState:
        """The generator's state (xoshiro256++ words, spare normal); assigning it continues exactly."""
    @rng_state.setter
    def rng_state(self, value: RngState) -> None: ...
def job_identity(job_json: str, unhashed: list[str], optional: list[tuple[str, str]]) -> str:
    """The id lierl gives a job file of these settings (the crate's ``identity``: one code for both sides)."""
