"""A robot for the report's 3D player: its URDF and its visual meshes, decimated, as one
JavaScript file ``assets/robots/<name>/robot.js`` shared by every clip page.

The player (three.js + urdf-loader) parses the URDF and asks for each mesh by the file
name the URDF gives; the file carries those meshes as base64 binary STL, because pages
opened from ``file://`` may not fetch files (Chromium blocks fetch/XHR there) but may run
``<script src>``. Meshes are reduced with quadric decimation (fast-simplification) to
``FACE_BUDGET`` triangles per robot: the shipped robots have 0.3-0.55 M triangles (27 and
19 MB of STL), which would make every report tens of MB; 24 k triangles keep a robot
recognisable link by link at about 1.6 MB. The file is rebuilt only when the URDF, a mesh,
the budget or this format changes (``.stamp``, from the robot folder's file sizes and
times).
"""

from __future__ import annotations

import base64
import hashlib
import json
import re
import struct
from pathlib import Path

import numpy as np

ASSET_FORMAT = "1"
FACE_BUDGET = 24_000
MIN_FACES = 60  # per mesh: small links keep their shape
STAMP = ".stamp"


def robot_asset(robot: str, assets_dir: Path) -> tuple[Path, dict]:
    """Write (if stale) ``assets_dir/robots/<robot>/robot.js``; return it and its facts."""
    from stages.robot.config import find_robot_yaml, load_config

    folder = find_robot_yaml(robot).parent
    stamp = _stamp(folder)
    out_dir = assets_dir / "robots" / folder.name
    js, facts_file = out_dir / "robot.js", out_dir / "facts.json"
    fresh = js.is_file() and facts_file.is_file() and (out_dir / STAMP).is_file()
    if fresh and (out_dir / STAMP).read_text() == stamp:
        return js, json.loads(facts_file.read_text())
    cfg = load_config(folder / "robot.yaml")
    urdf = (cfg.root / cfg.urdf).resolve()
    text = urdf.read_text()
    meshes = {name: _mesh_path(urdf, name) for name in visual_meshes(text)}
    loaded = {name: read_stl(path) for name, path in meshes.items()}
    total = sum(len(f) for _, f in loaded.values())
    keep = min(1.0, FACE_BUDGET / max(total, 1))
    encoded, kept = {}, 0
    for name, (verts, faces) in loaded.items():
        v, f = decimate(verts, faces, keep)
        kept += len(f)
        encoded[name] = base64.b64encode(binary_stl(v, f)).decode()
    feet = [cfg.keypoints[k].body for k in ("left_foot", "right_foot") if k in cfg.keypoints]
    facts = {
        "name": cfg.name,
        "base_body": cfg.base_body,
        "feet": feet,
        "faces_source": int(total),
        "faces_kept": int(kept),
    }
    payload = {**facts, "urdf": text, "meshes": encoded}
    out_dir.mkdir(parents=True, exist_ok=True)
    _write(js, f"MF.robot({json.dumps(payload, separators=(',', ':'))});\n")
    _write(facts_file, json.dumps(facts))
    _write(out_dir / STAMP, stamp)
    return js, facts


def _stamp(folder: Path) -> str:
    """The robot folder's file names, sizes and times, the budget and this format: what
    the asset is made from (checked on every report, so it must not read the meshes)."""
    h = hashlib.sha256(f"{ASSET_FORMAT}|{FACE_BUDGET}|{MIN_FACES}".encode())
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            st = p.stat()
            h.update(f"{p.relative_to(folder)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def visual_meshes(urdf_text: str) -> list[str]:
    """Mesh file names of the URDF's ``<visual>`` elements, as written (collision ones are not drawn)."""
    names = []
    for block in re.findall(r"<visual\b.*?</visual>", urdf_text, flags=re.S):
        names += re.findall(r"<mesh\b[^>]*\bfilename\s*=\s*\"([^\"]+)\"", block)
    return list(dict.fromkeys(names))


def _mesh_path(urdf: Path, name: str) -> Path:
    """A URDF mesh file name (relative, or ``package://pkg/...``) as a file beside the URDF."""
    rel = re.sub(r"^package://[^/]+/", "", name)
    for cand in (urdf.parent / rel, *urdf.parent.rglob(Path(rel).name)):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"{urdf}: mesh {name!r} not found beside the URDF")


def read_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float32, faces (F, 3) int32) of a binary or ASCII STL, shared vertices merged."""
    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else -1
    if len(data) == 84 + 50 * n:
        rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        tri = np.frombuffer(data, dtype=rec, count=n, offset=84)["v"].reshape(-1, 3)
    else:
        nums = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
        tri = np.array(nums, dtype=np.float32).reshape(-1, 3)
    if len(tri) == 0 or len(tri) % 3:
        raise ValueError(f"{path}: not a triangle STL")
    tri = np.ascontiguousarray(tri, dtype=np.float32)
    keyed = tri.view(np.dtype((np.void, 12))).ravel()  # exact-duplicate vertices, fast
    _, first, inverse = np.unique(keyed, return_index=True, return_inverse=True)
    return tri[first], inverse.reshape(-1, 3).astype(np.int32)


def decimate(verts: np.ndarray, faces: np.ndarray, keep: float) -> tuple[np.ndarray, np.ndarray]:
    """Quadric decimation to about ``keep`` of the faces (at least ``MIN_FACES``)."""
    target = max(MIN_FACES, int(round(keep * len(faces))))
    if target >= len(faces):
        return verts, faces
    import fast_simplification

    v, f = fast_simplification.simplify(verts, faces, target_reduction=1.0 - target / len(faces))
    return np.asarray(v, np.float32), np.asarray(f, np.int32)


def binary_stl(verts: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary STL bytes with per-face normals (three's STLLoader reads them)."""
    tri = verts[faces]  # (F, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rec = np.zeros(
        len(faces), dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    )
    rec["n"], rec["v"] = normal, tri
    return b"\0" * 80 + struct.pack("<I", len(faces)) + rec.tobytes()
