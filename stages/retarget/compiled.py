"""Compile a robot's per-frame functions to C once, cache the library, evaluate whole windows.

CasADi's SX virtual machine evaluates the per-frame Gauss-Newton block of Qinglong in
~50 us; compiled by gcc it takes ~15 us. The banded solver (``banded.py``) evaluates the
fused function ``full`` over every frame of a window each iteration, so the library also
holds a C loop over frames (``full_loop``) called once per window through ``ctypes``
with numpy buffers: no per-frame Python call, no CasADi DM conversion.

Building the SX model costs ~0.5 s and gcc a few seconds, which would dominate a
10-second clip. So the library is cached on disk under a key computed WITHOUT building
anything: the hash of the robot config, the robot's URDF/MJCF/YAML files, the CasADi
version and the engine's code fingerprint (``runner.fingerprint``: syntax trees of this
module and every project module it imports, transitively). A cached robot loads in
milliseconds (functions via ``casadi.external``, sizes from a JSON sidecar). Location:
``$MOTIONFORGE_CACHE/retarget`` (default ``~/.cache/motionforge/retarget``); ``runner
clean`` removes the libraries no robot of the cleaned pipelines would load
(``RetargetStage.own_cache_files``). Without a C compiler the SX functions are used as
they are (same results, slower).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from stages.retarget.frame_model import FULL_OUTPUTS, FrameModel, frame_model, param_layout

FUNCTIONS: tuple[str, ...] = (
    "residual", "gn", "grad", "ground", "feet_xy", "q_full", "keypoints", "full",
)  # fmt: skip
_LOOP_C = """
#include <stdlib.h>
static const long long mf_sizes[%(nout)d] = {%(sizes)s};
CASADI_SYMBOL_EXPORT int %(fn)s_loop(long long n, const double* x, const double* p, double** out) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  %(fn)s_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg + 2));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res + %(nout)d));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w + 1));
  int flag = 0;
  for (long long k = 0; k < n && !flag; ++k) {
    arg[0] = x + k * %(nx)d;
    arg[1] = p + k * %(np)d;
    for (int j = 0; j < %(nout)d; ++j) res[j] = out[j] + k * mf_sizes[j];
    flag = %(fn)s(arg, res, iw, w, 0);
  }
  free(arg); free(res); free(iw); free(w);
  return flag;
}
"""


def cache_dir() -> Path:
    """Where compiled libraries live."""
    root = os.environ.get("MOTIONFORGE_CACHE") or Path.home() / ".cache" / "motionforge"
    return Path(root) / "retarget"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the syntax trees of this module and every project module it imports."""
    from runner.fingerprint import CodeFingerprinter

    stages_root = Path(__file__).resolve().parents[1]
    files = CodeFingerprinter().fingerprint(Path(__file__), __name__, [stages_root])
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()


# Taken when this module is imported: a long-running process that outlives an edit of the
# sources must not write its (older) model under the newer code's key.
code_fingerprint()


def model_key(robot: Any) -> str:
    """Hash of everything the compiled functions depend on (no model building)."""
    h = hashlib.sha256(ca.__version__.encode())
    h.update(robot.config.model_dump_json().encode())
    root = Path(robot.config.root)
    for f in sorted([*root.glob("*.urdf"), *root.glob("*.xml"), *root.glob("*.yaml")]):
        h.update(f.name.encode() + f.read_bytes())
    h.update(code_fingerprint().encode())
    return h.hexdigest()[:16]


def library_path(robot: Any) -> Path:
    """The compiled library of a robot; its JSON sidecar has the same stem."""
    return cache_dir() / f"frame_{robot.name}-{model_key(robot)}.so"


class FullLoop:
    """``full`` over every frame of a window in one C call: (W, nx), (W, np) -> outputs.

    The outputs share one buffer (one allocation per call: the warm start calls this for
    chunks of two frames, where the per-call overhead is most of the cost).
    """

    def __init__(
        self, lib: Path, nx: int, n_param: int, shapes: list[tuple[int, int]], fn: str = "full"
    ) -> None:
        self._lib = ctypes.CDLL(str(lib))
        self._fn = getattr(self._lib, f"{fn}_loop")
        self._fn.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._fn.restype = ctypes.c_int
        self.nx, self.n_param, self.shapes = nx, n_param, shapes
        sizes = [r * c for r, c in shapes]
        self._offsets = np.concatenate([[0], np.cumsum(sizes)]).tolist()
        self._ptrs = ctypes.c_void_p * len(shapes)

    def __call__(self, X: np.ndarray, P: np.ndarray) -> list[np.ndarray]:
        X = np.ascontiguousarray(X, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        w = X.shape[0]
        off = self._offsets
        buf = np.empty(w * off[-1])
        base = buf.ctypes.data
        ptrs = self._ptrs(*[base + 8 * w * o for o in off[:-1]])
        if self._fn(w, X.ctypes.data, P.ctypes.data, ptrs):
            raise RuntimeError("compiled per-frame function failed")
        return [buf[w * a : w * b].reshape(w, c, r).transpose(0, 2, 1)  # column-major per frame
                for a, b, (r, c) in zip(off[:-1], off[1:], self.shapes)]  # fmt: skip


def evaluate_full(fm: FrameModel, X: np.ndarray, P: np.ndarray) -> list[np.ndarray]:
    """``full`` at every frame: X (W, nx), P (W, n_param) -> FULL_OUTPUTS as (W, rows, cols)."""
    if fm.loop is not None:
        return fm.loop(X, P)
    w = X.shape[0]
    res = fm.full.map(w)(X.T, P.T)
    out = []
    for i in range(len(FULL_OUTPUTS)):
        r, c = fm.full.size_out(i)
        out.append(np.asarray(res[i]).reshape(r, w, c).transpose(1, 0, 2))
    return out


def _meta(fm: FrameModel) -> dict[str, Any]:
    return {
        "nx": fm.nx,
        "n_param": fm.n_param,
        "n_residual": fm.n_residual,
        "n_ground": fm.n_ground,
        "ground_lower_m": fm.ground_lower_m.tolist(),
        "full_shapes": [list(fm.full.size_out(i)) for i in range(len(FULL_OUTPUTS))],
    }


def _write_library(funcs: list[ca.Function], loop: ca.Function, out: Path, meta: dict) -> None:
    """C code of ``funcs`` plus a loop over frames of ``loop`` (inputs ``(x, p)``), compiled
    to ``out``, with ``meta`` as its JSON sidecar; both written atomically."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise OSError("no C compiler")
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("frame.c", {"with_header": False})
        for f in funcs:
            cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "frame.c")
        shapes = [loop.size_out(i) for i in range(loop.n_out())]
        src.write_text(src.read_text() + _LOOP_C % {"fn": loop.name(),
            "nout": len(shapes), "sizes": ", ".join(str(r * c) for r, c in shapes),
            "nx": loop.size1_in(0), "np": loop.size1_in(1),
        })  # fmt: skip
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(f"{out.name}.{os.getpid()}.part")
        subprocess.run([compiler, "-shared", "-fPIC", "-O1", str(src), "-o", str(part)],
                       check=True, capture_output=True)  # fmt: skip
        sidecar = out.with_suffix(".json")
        meta_part = sidecar.with_name(f"{sidecar.name}.{os.getpid()}.part")
        meta_part.write_text(json.dumps(meta))
        os.replace(meta_part, sidecar)
        os.replace(part, out)  # atomic: concurrent processes never load a partial file


def _compile(fm: FrameModel, out: Path) -> None:
    _write_library([getattr(fm, f) for f in FUNCTIONS], fm.full, out, _meta(fm))


def _load(lib: Path) -> FrameModel:
    meta = json.loads(lib.with_suffix(".json").read_text())
    funcs = {f: ca.external(f, str(lib)) for f in FUNCTIONS}
    shapes = [tuple(s) for s in meta["full_shapes"]]
    return FrameModel(
        nx=meta["nx"],
        n_param=meta["n_param"],
        n_residual=meta["n_residual"],
        n_ground=meta["n_ground"],
        ground_lower_m=np.array(meta["ground_lower_m"]),
        loop=FullLoop(lib, meta["nx"], meta["n_param"], shapes),
        **funcs,
    )


_CACHE: dict[str, FrameModel] = {}


def _sizes(robot: Any) -> tuple[int, int]:
    """``(nx, n_param)`` the current code's frame model of ``robot`` has (nothing built)."""
    return 6 + robot.n_joints, param_layout(len(robot.keypoint_names))["all"].stop


def compiled_frame_model(robot: Any) -> FrameModel:
    """The robot's frame model with its functions loaded from the compiled library."""
    lib = library_path(robot)
    hit = _CACHE.get(lib.name)
    if hit is not None:
        return hit
    if not (lib.exists() and lib.with_suffix(".json").exists()):
        try:
            _compile(frame_model(robot), lib)
        except (OSError, subprocess.CalledProcessError):
            fm = _CACHE[lib.name] = frame_model(robot)
            return fm
    fm = _load(lib)
    if (fm.nx, fm.n_param) != _sizes(robot):  # written by a process running older code
        _compile(frame_model(robot), lib)
        fm = _load(lib)
    _CACHE[lib.name] = fm
    return fm


def loop_library_path(name: str, key: str) -> Path:
    """Where :func:`compiled_loop` keeps the library of ``name`` and ``key`` (and, with the
    suffix ``.json``, its sidecar)."""
    return cache_dir() / f"{name}-{key}.so"


def compiled_loop(build: Any, name: str, key: str) -> FullLoop | None:
    """The per-frame CasADi function ``build()`` (named ``name``, inputs ``(x, p)``)
    compiled to C with its loop over frames, cached as ``<cache_dir>/<name>-<key>.so``
    (``key`` must change with everything the function depends on): a ``FullLoop`` of it,
    or None without a C compiler."""
    lib = loop_library_path(name, key)
    meta = lib.with_suffix(".json")
    if not (lib.exists() and meta.exists()):
        f = build()
        shapes = [list(f.size_out(i)) for i in range(f.n_out())]
        try:
            _write_library([f], f, lib, {"nx": f.size1_in(0), "n_param": f.size1_in(1),
                                         "shapes": shapes})  # fmt: skip
        except (OSError, subprocess.CalledProcessError):
            return None
    m = json.loads(meta.read_text())
    return FullLoop(lib, m["nx"], m["n_param"], [tuple(s) for s in m["shapes"]], name)
