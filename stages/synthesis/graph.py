"""The motion graph (seed 3.5; Kovar, Gleicher and Pighin 2002).

Nodes are segments of clips (``segments.csv`` of the segment stage) or whole clips. An
edge A -> B leaves A at frame a and enters B at frame b, where the W-frame windows
A[a, a+W) and B[b, b+W) are most alike. Exit frames are searched in the last
``search_frames`` of A (and not before A's middle), entry frames in the first
``search_frames`` of B (and not after B's middle minus W), so every visit plays the bulk
of its node and the entry window always ends before the exit window starts.

Two window distances (both RMS, so a threshold reads as a typical per-joint error):

* ``joint_angle``, the seed's ``d = sqrt(sum_i w_i (theta_1i - theta_2i)^2)`` with theta
  the geodesic angle between local joint rotations, normalised by ``sum_i w_i`` and
  averaged over samples of the window (rad). The root joint enters heading-free: its
  rotation relative to its own heading at the window's first frame.
* ``point_cloud`` (Kovar): joint positions over the window after moving each window's
  first root onto the origin and its heading onto +x (m).

Calm windows: a blend smears whatever happens inside it, so a window containing an
impact (a jump's landing, a kick) would carry that impact into the transition. Candidate
windows whose peak joint acceleration (see ``smoothness``) exceeds ``calm_ratio`` x the
clip's per-joint 99th percentile are left out of the search (all are kept when none is
calm). When a node side has no calm window, the search there uses its calmest windows
(within 10 % of the lowest peak) and that side is marked rough: the random walk takes no
blended edge through it (natural edges only), a sequence still can.

Consecutive segments of one clip are joined by *natural* edges (cost 0, no blend).
Nodes of different skeletons are never connected. Dead ends are pruned by keeping the
largest strongly connected component (by frames).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stages.motion import Motion, quat
from stages.synthesis.transition import heading_yaw, yaw_quat


class Node(NamedTuple):
    """A playable piece of a clip; frames 0-based inclusive."""

    id: int
    item: str
    start: int
    end: int
    label: str  # the segment label (seg<i>) or clip<i> (a piece of a clip without segments)
    behaviour: str  # from a labels file, "" when none

    @property
    def n_frames(self) -> int:
        return self.end - self.start + 1

    @property
    def name(self) -> str:
        return f"{self.item}:{self.label}"


class Edge(NamedTuple):
    """A transition: leave ``src`` at clip frame ``exit_frame`` (first frame of A's blend
    window), enter ``dst`` at clip frame ``entry_frame``. Natural edges: exit = end + 1."""

    src: int
    dst: int
    exit_frame: int
    entry_frame: int
    cost: float
    natural: bool


class GraphParams(NamedTuple):
    distance: str  # joint_angle | point_cloud
    blend_frames: int
    search_frames: int
    stride: int
    window_samples: int
    weights: dict[str, float]  # joint name -> weight of the joint-angle distance
    default_weight: float = 1.0
    calm_ratio: float | None = 1.0  # None: every window is a candidate
    smooth_frames: int = 13


def skeleton_key(m: Motion) -> tuple:
    """Nodes can be joined only when joint names, parents, offsets (to 0.1 mm) and frame
    rate (to 0.01 fps) agree (:func:`common_skeleton` makes offsets agree)."""
    return (
        m.joint_names, tuple(m.parents.tolist()), tuple(np.round(m.offsets, 4).ravel().tolist()),
        round(m.fps, 2),
    )  # fmt: skip


def topology_key(m: Motion) -> tuple:
    """Joint names, parents and frame rate: what must agree before bone lengths can."""
    return (m.joint_names, tuple(m.parents.tolist()), round(m.fps, 2))


def rest_hip_height(m: Motion) -> float:
    """Height of the root above the lowest joint in the rest pose (all rotations identity)."""
    pos = np.zeros((len(m.parents), 3))
    for j, p in enumerate(m.parents.tolist()):
        pos[j] = m.offsets[j] if p < 0 else pos[p] + m.offsets[j]
    return float(pos[0, 2] - pos[:, 2].min())


def common_skeleton(motions: dict[str, Motion]) -> dict[str, Motion]:
    """Clips with the same joints but other bone lengths (other performers) put on the
    skeleton of the first such clip: local rotations kept, root translation scaled by the
    ratio of rest hip heights, so steps and the pelvis height match the new legs."""
    ref: dict[tuple, Motion] = {}
    out = {}
    for item, m in motions.items():
        base = ref.setdefault(topology_key(m), m)
        if base is m or np.allclose(base.offsets, m.offsets, atol=1e-4):
            out[item] = m
            continue
        scale = rest_hip_height(base) / max(rest_hip_height(m), 1e-9)
        out[item] = m.replace(offsets=base.offsets.copy(), root_pos=m.root_pos * scale)
    return out


def entry_range(n: Node, w: int, search: int) -> np.ndarray:
    """Candidate entry frames b of a node (window B[b, b+W) in the node's first half)."""
    mid = (n.start + n.end) // 2
    hi = min(n.start + search, mid - w)
    return np.arange(n.start, hi + 1)


def exit_range(n: Node, w: int, search: int) -> np.ndarray:
    """Candidate exit frames a of a node (window A[a, a+W) in the node's second half)."""
    mid = (n.start + n.end) // 2
    last = n.end - w + 1
    return np.arange(max(mid, last - search), last + 1)


class ClipDescriptors:
    """Per-clip pose data for window distances, computed once per clip."""

    def __init__(self, m: Motion):
        self.rot = m.rotations  # (T, J, 4)
        self.yaw = heading_yaw(m.rotations[:, 0])  # (T,)
        self.root = m.root_pos
        self._pos: np.ndarray | None = None
        self._motion = m

    @property
    def positions(self) -> np.ndarray:
        if self._pos is None:
            self._pos = self._motion.positions()
        return self._pos

    def windows(self, frames: np.ndarray, offsets: np.ndarray, kind: str) -> np.ndarray:
        """Descriptors (N, K, ...) of windows starting at ``frames``, sampled at ``offsets``."""
        idx = frames[:, None] + offsets[None, :]  # (N, K)
        unyaw = yaw_quat(-self.yaw[frames])[:, None]  # (N, 1, 4)
        if kind == "joint_angle":
            rot = self.rot[idx].copy()  # (N, K, J, 4)
            rot[:, :, 0] = quat.multiply(unyaw, rot[:, :, 0])
            return rot
        origin = self.root[frames].copy()
        origin[:, 2] = 0.0
        p = self.positions[idx] - origin[:, None, None, :]  # (N, K, J, 3)
        return quat.rotate(unyaw[:, :, None], p)


def window_distance(da: np.ndarray, db: np.ndarray, kind: str, weights: np.ndarray) -> np.ndarray:
    """(Na, Nb) RMS distance between every window of ``da`` and every window of ``db``."""
    if kind == "joint_angle":
        dots = np.abs(np.einsum("akjc,bkjc->abkj", da, db, optimize=True))
        ang = 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))  # (Na, Nb, K, J) rad
        d2 = (ang**2 @ weights) / weights.sum()
        return np.sqrt(d2.mean(axis=2))
    fa = da.reshape(len(da), -1)
    fb = db.reshape(len(db), -1)
    d2 = (fa**2).sum(1)[:, None] + (fb**2).sum(1)[None, :] - 2.0 * fa @ fb.T
    return np.sqrt(np.maximum(d2, 0.0) / (da.shape[1] * da.shape[2]))


class MotionGraph:
    """Nodes, best frame pairs between every compatible ordered pair, and edges."""

    def __init__(self, motions: dict[str, Motion], nodes: list[Node], p: GraphParams):
        self.motions = motions
        self.nodes = nodes
        self.p = p
        self._desc = {item: ClipDescriptors(m) for item, m in motions.items()}
        self._keys = {item: skeleton_key(m) for item, m in motions.items()}
        self._weights = {
            item: np.array([p.weights.get(n, p.default_weight) for n in m.joint_names])
            for item, m in motions.items()
        }
        self._best: dict[tuple[int, int], Edge] = {}
        w = p.blend_frames
        self._offsets = np.unique(np.round(np.linspace(0, w - 1, p.window_samples)).astype(int))
        peak = {item: self._window_peak(m) for item, m in motions.items()} if p.calm_ratio else {}
        self.rough: set[tuple[int, str]] = set()  # (node id, "entry"/"exit") without a calm window
        self._entry = {
            n.id: self._calm(n, "entry", entry_range(n, w, p.search_frames), peak) for n in nodes
        }
        self._exit = {
            n.id: self._calm(n, "exit", exit_range(n, w, p.search_frames), peak) for n in nodes
        }
        self._cache: dict[tuple[int, str], np.ndarray] = {}
        self._minima: dict[tuple[int, int, str], list[Edge]] = {}

    def _window_peak(self, m: Motion) -> np.ndarray:
        """(T,) peak acceleration ratio of the window starting at each frame (and 2 frames
        either side), against the clip's own per-joint 99th percentiles."""
        from stages.synthesis.smoothness import joint_speed_accel, source_reference

        speed, acc = joint_speed_accel(m.rotations, m.fps, self.p.smooth_frames)
        ref = source_reference([speed], [acc])
        r = np.zeros(m.n_frames)
        r[1 : len(acc) + 1] = (acc / ref.accel_p99).max(axis=1)
        span = self.p.blend_frames + 4
        padded = np.pad(r, (2, span), mode="edge")  # padded[f] = r[f - 2]
        return np.lib.stride_tricks.sliding_window_view(padded, span).max(axis=1)[: m.n_frames]

    def _calm(
        self, n: Node, side: str, frames: np.ndarray, peaks: dict[str, np.ndarray]
    ) -> np.ndarray:
        """Calm candidate frames of one side of a node, strided."""
        if n.item in peaks and len(frames):
            pk = peaks[n.item][frames]
            calm = frames[pk <= self.p.calm_ratio]
            if len(calm) == 0:
                self.rough.add((n.id, side))
                calm = frames[pk <= 1.1 * pk.min()]
            frames = calm
        return frames[:: self.p.stride]

    def compatible(self, a: Node, b: Node) -> bool:
        return self._keys[a.item] == self._keys[b.item]

    def natural(self, a: Node, b: Node) -> bool:
        """B directly follows A in the same clip."""
        return a.item == b.item and b.start == a.end + 1

    def _windows(self, node: Node, side: str) -> np.ndarray:
        key = (node.id, side)
        if key not in self._cache:
            frames = self._exit[node.id] if side == "exit" else self._entry[node.id]
            self._cache[key] = self._desc[node.item].windows(frames, self._offsets, self.p.distance)
        return self._cache[key]

    def _distances(self, a: Node, b: Node) -> np.ndarray:
        """(exit candidates of A, entry candidates of B) window distances."""
        return window_distance(
            self._windows(a, "exit"), self._windows(b, "entry"), self.p.distance,
            self._weights[a.item],
        )  # fmt: skip

    def best(self, a: Node, b: Node) -> Edge:
        """The best transition A -> B (natural when B follows A), whatever its cost."""
        key = (a.id, b.id)
        if key not in self._best:
            if self.natural(a, b):
                self._best[key] = Edge(a.id, b.id, a.end + 1, b.start, 0.0, True)
            else:
                d = self._distances(a, b)
                i, j = np.unravel_index(int(np.argmin(d)), d.shape)
                self._best[key] = self._edge(a, b, i, j, float(d[i, j]))
        return self._best[key]

    def _edge(self, a: Node, b: Node, i: int, j: int, cost: float) -> Edge:
        return Edge(a.id, b.id, int(self._exit[a.id][i]), int(self._entry[b.id][j]), cost, False)

    def candidates(self, a: Node, b: Node, allow_rough: bool = False) -> list[Edge]:
        """Every blended transition A -> B at a local minimum of the distance matrix
        (Kovar et al.: a frame pair no neighbouring pair beats), cheapest first. A == B is
        a loop within one node (a walk cycle transitions to itself)."""
        from scipy.ndimage import minimum_filter

        if self.natural(a, b):
            return []
        if not allow_rough and ((a.id, "exit") in self.rough or (b.id, "entry") in self.rough):
            return []
        key = (a.id, b.id, "minima")
        if key not in self._minima:
            d = self._distances(a, b)
            if d.size == 0:
                self._minima[key] = []
            else:
                is_min = d <= minimum_filter(d, size=3, mode="nearest")
                ii, jj = np.nonzero(is_min)
                order = np.argsort(d[ii, jj], kind="stable")
                self._minima[key] = [
                    self._edge(a, b, int(ii[k]), int(jj[k]), float(d[ii[k], jj[k]])) for k in order
                ]
        return self._minima[key]

    def local_minima_costs(self) -> np.ndarray:
        """Costs of every candidate transition between compatible nodes (for the
        adaptive threshold)."""
        costs = [
            e.cost
            for a in self.nodes
            for b in self.nodes
            if self.compatible(a, b)
            for e in self.candidates(a, b, allow_rough=True)
        ]
        return np.asarray(costs, dtype=float)

    def edges(self, threshold: float, allow_rough: bool = False) -> list[Edge]:
        """Natural edges plus every candidate transition with cost <= ``threshold``
        (through rough windows too when ``allow_rough``)."""
        out = []
        for a in self.nodes:
            for b in self.nodes:
                if not self.compatible(a, b):
                    continue
                if self.natural(a, b):
                    out.append(self.best(a, b))
                    continue
                out += [e for e in self.candidates(a, b, allow_rough) if e.cost <= threshold]
        return out


def largest_strong_component(nodes: list[Node], edges: list[Edge]) -> tuple[list[Node], list[Edge]]:
    """Prune dead ends: keep the strongly connected component with the most frames.

    In it every node can be left and reached again, so a random walk never gets stuck.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    index = {n.id: i for i, n in enumerate(nodes)}
    rows = [index[e.src] for e in edges]
    cols = [index[e.dst] for e in edges]
    adj = csr_matrix((np.ones(len(edges)), (rows, cols)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(adj, directed=True, connection="strong")
    frames = np.bincount(labels, weights=[n.n_frames for n in nodes])
    has_edge = np.zeros(len(frames), dtype=bool)
    for r, c in zip(rows, cols):
        if labels[r] == labels[c]:
            has_edge[labels[r]] = True
    frames = np.where(has_edge, frames, -1.0)  # a lone node without a self-loop is a dead end
    keep = int(np.argmax(frames))
    if frames[keep] < 0:
        return [], []
    kept = [n for n, lab in zip(nodes, labels) if lab == keep]
    ids = {n.id for n in kept}
    return kept, [e for e in edges if e.src in ids and e.dst in ids]
