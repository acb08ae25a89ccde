"""``benchmarks/seed_tables.py --fast``: every seed experiment runs and our numbers hold."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("seed_tables", ROOT / "benchmarks/seed_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_seed_tables_fast_path(tmp_path: Path, capsys):
    out = tmp_path / "seed.json"
    assert _module().main(["--fast", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    printed = capsys.readouterr().out
    for name in ("fk", "workspace", "masses", "table3", "table4", "table5", "pd", "table7"):
        assert f"== {name}" in printed and "seed" in r[name] and "ours" in r[name]
    # FK: derived D-H tables and MuJoCo agree with Pinocchio to rounding (seed: cm, 0.03 m)
    assert max(r["fk"]["ours"]["dh_vs_pinocchio_max_m"].values()) < 1e-9
    assert r["fk"]["ours"]["pinocchio_vs_mujoco_max_m"] < 1e-9
    # workspace: arms reach every direction, legs mostly the lower hemisphere
    ws = r["workspace"]["ours"]
    assert ws["left_arm"]["sphere_coverage"] > 0.9
    assert (
        ws["left_leg"]["lower_hemisphere_coverage"]
        > 3 * ws["left_leg"]["upper_hemisphere_coverage"]
    )
    # Table 2 as printed sums to 139.99 %; de Leva to 100 %
    assert r["masses"]["seed"]["sum_percent"] == 139.99
    assert r["masses"]["ours"]["sum_percent"] == 100.0
    # Table 3: the seed's absolute R = 60000 finds nothing on our features; R_ratio does
    row = r["table3"]["ours"]["rows"][0]
    assert row["R"] == 60000 and row["ours_absolute_R"]["Q"] == 0
    assert row["ours_R_ratio"]["A"] >= 3
    # Table 4: proposed ahead of the raw-quaternion baseline in the same run
    t4 = r["table4"]["ours"]
    prop, base = t4["proposed (69-dim)"], t4["baseline (raw quaternions)"]
    assert prop["precision"] > base["precision"] and prop["recall"] > base["recall"]
    assert r["table5"]["ours"]["13_30"]["cycles"] >= 4  # the jog at the end
    # 5.6: the seed's Kp 0.5 / Kd 0.3 neither track (base held) nor hold Qinglong up
    pd = r["pd"]["ours"]
    held_seed, held_cfg = pd["fixed base, seed gains"], pd["fixed base, config gains"]
    assert held_seed["tracking_rmse_rad"] > 10 * held_cfg["tracking_rmse_rad"]
    assert pd["free base, seed gains"]["fell"] and not pd["free base, config gains"]["fell"]
    assert len(r["table7"]["ours"]) == 10
