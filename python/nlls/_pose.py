"""A rigid transform as nlls returns it: translation and unit quaternion, and the 4 × 4 matrix."""

from __future__ import annotations

import numpy as np


class Pose:
    """A rigid transform ``T = [R t; 0 1]``.

    ``t`` is the translation in metres, ``q_wxyz`` the unit quaternion of ``R`` (scalar first,
    ``w >= 0``), ``matrix`` the 4 × 4 homogeneous matrix. A pose can be given back as a
    starting guess (``init={"c_T_arm": pose}``).

    >>> p = Pose([0.1, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    >>> p.matrix[0, 3]
    0.1
    """

    __slots__ = ("t", "q_wxyz")

    def __init__(self, t, q_wxyz):
        self.t = np.asarray(t, dtype=float).reshape(3)
        q = np.asarray(q_wxyz, dtype=float).reshape(4)
        norm = float(np.linalg.norm(q))
        if not np.isfinite(norm) or abs(norm - 1.0) > 1e-3:
            raise ValueError(f"quaternion norm {norm} is not 1 (q_wxyz = {q.tolist()})")
        q = q / norm
        self.q_wxyz = -q if q[0] < 0 else q

    @classmethod
    def from_matrix(cls, matrix) -> "Pose":
        """The pose of a 4 × 4 homogeneous matrix whose upper-left block is a rotation."""
        m = np.asarray(matrix, dtype=float)
        if m.shape != (4, 4):
            raise ValueError(f"a pose matrix must have shape (4, 4), got {m.shape}")
        r = m[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-5) or np.linalg.det(r) < 0:
            raise ValueError("the upper-left 3 × 3 block is not a rotation")
        return cls(m[:3, 3], _quaternion(r))

    @property
    def rotation(self) -> np.ndarray:
        """The 3 × 3 rotation matrix ``R``."""
        w, x, y, z = self.q_wxyz
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    @property
    def matrix(self) -> np.ndarray:
        """The 4 × 4 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.t
        return m

    def to_json(self) -> dict:
        """``{"t": [...], "q_wxyz": [...]}``, the format's pose keys."""
        return {"t": self.t.tolist(), "q_wxyz": self.q_wxyz.tolist()}

    def __repr__(self) -> str:
        t = ", ".join(f"{v:.6g}" for v in self.t)
        q = ", ".join(f"{v:.6g}" for v in self.q_wxyz)
        return f"Pose(t=[{t}], q_wxyz=[{q}])"


def _quaternion(r: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    trace = np.trace(r)
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)
