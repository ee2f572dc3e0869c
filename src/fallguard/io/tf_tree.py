"""A TF buffer built from ``/tf`` and ``/tf_static`` samples: chain lookups with interpolation.

Each edge of the tree is ``parent -> child`` with the transform ``T_parent_child``
(maps child-frame points to parent-frame points), as in ``geometry_msgs/TransformStamped``.
A lookup ``T_target_source`` at time t walks from both frames up to their common
ancestor and composes the edges, each interpolated at t: translation linearly,
rotation by quaternion slerp. Static edges hold at every time.

This is the offline counterpart of ``tf2_ros.Buffer``: the bag reader and the ROS 2 node
(``/tf``, ``/tf_static``) use it; the ROS 1 node uses the real one.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fallguard.errors import FallguardError
from fallguard.geometry import invert_transform


class TfLookupError(FallguardError):
    """A transform cannot be computed (unknown frame, disconnected tree, time out of range)."""


def _normalize_frame(name: str) -> str:
    # tf2 drops a leading slash (tf1 style "/map" == "map").
    return name[1:] if name.startswith("/") else name


def slerp(q0_xyzw: np.ndarray, q1_xyzw: np.ndarray, t: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (x, y, z, w), ``t`` in [0, 1]."""
    q0 = np.asarray(q0_xyzw, dtype=np.float64)
    q1 = np.asarray(q1_xyzw, dtype=np.float64)
    dot = float(q0 @ q1)
    if dot < 0.0:  # take the short way round
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: lerp is exact enough and avoids 0/0
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    s = np.sin(theta)
    q_slerp: np.ndarray = (np.sin((1.0 - t) * theta) * q0 + np.sin(t * theta) * q1) / s
    return q_slerp


def transform_matrix(translation_m: npt.ArrayLike, rotation_xyzw: npt.ArrayLike) -> np.ndarray:
    """4x4 float64 transform from a translation (m) and a quaternion (x, y, z, w).

    The quaternion is normalized first. The rotation is written out in scalar arithmetic,
    in the operation order of ``scipy.spatial.transform.Rotation.from_quat(q).as_matrix()``
    (the same bits; ``tests/test_tf_tree.py`` compares them) at a tenth of its cost:
    a live node makes one per TF edge and frame.

    Raises ValueError for a quaternion that is not 4 numbers or has zero norm.
    """
    q = np.asarray(rotation_xyzw, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f"a quaternion has 4 elements (x, y, z, w), got shape {q.shape}")
    x, y, z, w = q.tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        raise ValueError("a zero-norm quaternion is no rotation")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    T = np.array(
        [
            [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw), 0.0],
            [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw), 0.0],
            [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    T[:3, 3] = translation_m
    return T


@dataclass
class _Edge:
    parent: str
    static: bool = False
    stamps_s: list[float] = field(default_factory=list)
    translations_m: list[np.ndarray] = field(default_factory=list)
    rotations_xyzw: list[np.ndarray] = field(default_factory=list)
    #: A static edge's matrix, made at its first lookup (a live node looks up every frame).
    _static_T: np.ndarray | None = None

    def insert(self, stamp_s: float, t_m: np.ndarray, q_xyzw: np.ndarray) -> None:
        self._static_T = None
        i = bisect.bisect_right(self.stamps_s, stamp_s)
        if i > 0 and self.stamps_s[i - 1] == stamp_s:  # same stamp again: the newest wins
            self.translations_m[i - 1], self.rotations_xyzw[i - 1] = t_m, q_xyzw
            return
        self.stamps_s.insert(i, stamp_s)
        self.translations_m.insert(i, t_m)
        self.rotations_xyzw.insert(i, q_xyzw)

    def at(self, stamp_s: float, tolerance_s: float, child: str) -> np.ndarray:
        """``T_parent_child`` at ``stamp_s`` (4x4), interpolated between the bracketing samples."""
        if self.static:
            if self._static_T is None:
                self._static_T = transform_matrix(self.translations_m[-1], self.rotations_xyzw[-1])
            return self._static_T.copy()
        stamps = self.stamps_s
        i = bisect.bisect_left(stamps, stamp_s)
        if i < len(stamps) and stamps[i] == stamp_s:
            return transform_matrix(self.translations_m[i], self.rotations_xyzw[i])
        if i == 0 or i == len(stamps):
            # Outside the samples: allow holding the nearest one within the tolerance.
            j = 0 if i == 0 else len(stamps) - 1
            gap_s = abs(stamps[j] - stamp_s)
            if gap_s > tolerance_s:
                side = "before the first" if i == 0 else "after the last"
                raise TfLookupError(
                    f"{self.parent}->{child} at {stamp_s:.3f} s is {gap_s:.3f} s {side} sample "
                    f"(extrapolation limit {tolerance_s} s)"
                )
            return transform_matrix(self.translations_m[j], self.rotations_xyzw[j])
        t0, t1 = stamps[i - 1], stamps[i]
        a = (stamp_s - t0) / (t1 - t0)
        trans = (1.0 - a) * self.translations_m[i - 1] + a * self.translations_m[i]
        rot = slerp(self.rotations_xyzw[i - 1], self.rotations_xyzw[i], a)
        return transform_matrix(trans, rot)


class TfBuffer:
    """Transforms between frames over time, from TF samples.

    Parameters
    ----------
    extrapolation_tolerance_s : float
        How far before the first / after the last sample of a dynamic edge a lookup
        may hold that sample instead of failing (tf2 fails at once; recorded bags often
        start the images a few ms before the first ``/tf``).
    """

    def __init__(
        self, extrapolation_tolerance_s: float = 0.1, jump_back_s: float = math.inf
    ) -> None:
        self.extrapolation_tolerance_s = extrapolation_tolerance_s
        self.jump_back_s = jump_back_s
        self._edges: dict[str, _Edge] = {}  # keyed by child frame (a child has one parent)

    def add(
        self,
        parent: str,
        child: str,
        stamp_s: float,
        translation_m: npt.ArrayLike,
        rotation_xyzw: npt.ArrayLike,
        *,
        static: bool = False,
    ) -> bool:
        """Add one sample of ``T_parent_child`` (a ``TransformStamped``).

        Returns True when the sample restarted the edge's history (see ``jump_back_s``).
        """
        parent, child = _normalize_frame(parent), _normalize_frame(child)
        if parent == child:
            raise TfLookupError(f"transform from {parent!r} to itself")
        q = np.asarray(rotation_xyzw, dtype=np.float64)
        norm = float(np.linalg.norm(q))
        if not np.isfinite(norm) or norm < 1e-9:
            raise TfLookupError(f"{parent}->{child}: invalid quaternion {q.tolist()}")
        t = np.asarray(translation_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(t)):
            raise TfLookupError(f"{parent}->{child}: non-finite translation {t.tolist()}")
        edge = self._edges.get(child)
        jumped = (
            edge is not None
            and not static
            and bool(edge.stamps_s)
            and stamp_s < edge.stamps_s[-1] - self.jump_back_s
        )
        if edge is None or edge.parent != parent or edge.static != static or jumped:
            # A re-parented frame or a dynamic/static switch starts its history anew.
            edge = self._edges[child] = _Edge(parent=parent, static=static)
        edge.insert(float(stamp_s), t, q / norm)
        return jumped

    def forget_before(self, stamp_s: float) -> None:
        """Drop dynamic samples older than ``stamp_s`` (a live buffer must not grow forever).

        Each edge keeps its newest sample before ``stamp_s``, so lookups at ``stamp_s`` and
        later still interpolate; static edges are kept whole.
        """
        for edge in self._edges.values():
            if edge.static:
                continue
            keep_from = bisect.bisect_left(edge.stamps_s, stamp_s) - 1
            if keep_from > 0:
                del edge.stamps_s[:keep_from]
                del edge.translations_m[:keep_from]
                del edge.rotations_xyzw[:keep_from]

    @property
    def frames(self) -> set[str]:
        """Every frame name seen."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def parent_of(self, frame: str) -> str | None:
        edge = self._edges.get(_normalize_frame(frame))
        return edge.parent if edge else None

    def _chain_to_root(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
            if len(chain) > len(self._edges) + 1:
                raise TfLookupError(f"the TF tree has a cycle through {frame!r}")
        return chain

    def lookup(self, target: str, source: str, stamp_s: float) -> np.ndarray:
        """``T_target_source`` (4x4 float64; maps ``source`` points to ``target``) at ``stamp_s``.

        Raises TfLookupError for an unknown frame, frames in different trees, or a time
        outside a dynamic edge's samples (beyond the extrapolation tolerance).
        """
        target, source = _normalize_frame(target), _normalize_frame(source)
        for name in (target, source):
            # A child is a key; a root only a parent (the set of every frame is made only
            # for the error: a live node looks up every frame).
            if name not in self._edges and all(e.parent != name for e in self._edges.values()):
                listing = ", ".join(sorted(self.frames)) or "none"
                raise TfLookupError(f"frame {name!r} is not in the TF tree (frames: {listing})")
        if target == source:
            return np.eye(4)
        up_source = self._chain_to_root(source)
        up_target = self._chain_to_root(target)
        common = next((f for f in up_source if f in set(up_target)), None)
        if common is None:
            raise TfLookupError(
                f"{target!r} and {source!r} are not connected (roots {up_target[-1]!r} "
                f"and {up_source[-1]!r})"
            )
        T_common_source = self._compose(up_source[: up_source.index(common)], stamp_s)
        T_common_target = self._compose(up_target[: up_target.index(common)], stamp_s)
        if T_common_target is None:  # target is the common ancestor (e.g. map -> camera)
            return T_common_source if T_common_source is not None else np.eye(4)
        T_target_common = invert_transform(T_common_target)
        return T_target_common if T_common_source is None else T_target_common @ T_common_source

    def _compose(self, up: list[str], stamp_s: float) -> np.ndarray | None:
        """``T_ancestor_frame`` of the chain ``up`` (a frame, then its parents below the
        ancestor) at ``stamp_s``; None for an empty chain (the identity, not multiplied)."""
        T: np.ndarray | None = None
        for child in up:
            T_parent_child = self._edges[child].at(stamp_s, self.extrapolation_tolerance_s, child)
            T = T_parent_child if T is None else T_parent_child @ T
        return T
