"""The stress set: motions built from the shipped clips that no parameter was tuned on.

Every shipped BVH clip time-reversed, sped up 2x and mirrored (left/right); the 3dsMax
CMU clips (131_01, 131_03) spliced in 2-second pieces with abrupt pose changes at every
junction; two clips longer than 60 s (dance-like: the 131 clips and 01_01 in forward,
reversed, mirrored and 2x variants, spliced); and the synthesised sequence of the default
pipeline (``outputs/synthesize/synth/motion.npz``) when it exists. The edits are
``stages/motion/transforms.py``; docs/retargeting.md ("Stress set") lists the clips.

    python benchmarks/stress_set.py --out stress/      # write stress/<name>.npz
    # then: datasets: {stress: {path: "stress/*.npz"}} and a retarget stage on it

Used by ``benchmarks/retarget_bench.py`` (section "stress set").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stages.motion import Motion, load_motion, save_motion  # noqa: E402
from stages.motion.transforms import mirror, reverse, speed_up, splice  # noqa: E402

#: Shipped BVH clips every variant is made of (name in retarget_bench.CLIPS).
BASE_CLIPS = ("01_01", "131_01", "131_03", "bandai_wave", "goose_step")
SYNTH = ROOT / "outputs" / "synthesize" / "synth" / "motion.npz"


def _pieces(m: Motion, seconds: float) -> list[Motion]:
    n = max(1, int(round(seconds * m.fps)))
    return [m.replace(root_pos=m.root_pos[i : i + n], rotations=m.rotations[i : i + n])
            for i in range(0, m.n_frames - n + 1, n)]  # fmt: skip


def _long(parts: list[Motion], seconds: float) -> Motion:
    """Parts spliced in turn (repeating) until the clip is longer than ``seconds``."""
    out, i = [], 0
    while sum(p.n_frames for p in out) / parts[0].fps <= seconds:
        out.append(parts[i % len(parts)])
        i += 1
    return splice(out)


def stress_set(load_clip) -> dict[str, Motion]:  # noqa: ANN001 (retarget_bench.load_clip)
    """name -> motion; ``load_clip(name, max_seconds)`` ingests a shipped clip."""
    base = {c: load_clip(c, None) for c in BASE_CLIPS}
    out: dict[str, Motion] = {}
    for c, m in base.items():
        out[f"{c}_reversed"] = reverse(m)
        out[f"{c}_fast2x"] = speed_up(m, 2)
        out[f"{c}_mirrored"] = mirror(m)
    a, b = base["131_01"], base["131_03"]
    pa, pb = _pieces(a, 2.0), _pieces(mirror(reverse(b)), 2.0)
    out["131_spliced"] = splice([p for pair in zip(pa, pb) for p in pair])
    variants_131 = [a, mirror(b), speed_up(reverse(a), 2), b, mirror(a), reverse(b),
                    speed_up(mirror(a), 2), mirror(reverse(b))]  # fmt: skip
    out["131_dance_long"] = _long(variants_131, 63.0)
    c = base["01_01"]
    out["01_01_long"] = _long([c, mirror(reverse(c)), speed_up(c, 2), speed_up(mirror(c), 2)], 63.0)
    if SYNTH.is_file():
        out["synth"] = load_motion(SYNTH)
    return out


def main() -> None:
    from benchmarks.retarget_bench import load_clip

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for <name>.npz")
    args = ap.parse_args()
    for name, m in stress_set(load_clip).items():
        path = save_motion(m, args.out / name)
        target = args.out / f"{name}.npz"
        path.replace(target)
        path.parent.rmdir()
        print(f"{target}: {m.n_frames} frames, {m.duration_s:.1f} s")


if __name__ == "__main__":
    main()
