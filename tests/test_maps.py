"""The ``python -m multiuav.maps`` CLI on ``tiny``, into a temporary folder."""

from __future__ import annotations

import json

from multiuav.config import BAND_NAMES
from multiuav.maps import main


def test_maps_cli_writes_every_map_and_a_consistent_summary(tmp_path, capsys):
    out = tmp_path / "maps"
    assert main(["--scenario", "tiny", "--height", "70", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    want = {"city.png", "los_h70.png"} | {f"{kind}_{b}_h70.png" for b in BAND_NAMES
                                          for kind in ("sinr", "serving")}
    assert set(summary["files"]) == want
    assert sorted(p.name for p in out.iterdir()) == sorted(want | {"summary.json"})
    for name in want:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["scenario"] == "tiny" and summary["height_m"] == 70.0
    assert 0.0 <= summary["los_fraction"] <= 1.0
    for band in BAND_NAMES:
        p5, p50, p95 = summary["bands"][band]["sinr_db_percentiles_5_50_95"]
        assert p5 <= p50 <= p95
    printed = capsys.readouterr().out
    assert f"wrote {len(want)} maps" in printed and "sub6" in printed


def test_maps_cli_rejects_a_height_off_the_lattice(tmp_path, capsys):
    assert main(["--scenario", "tiny", "--height", "65", "--out", str(tmp_path)]) == 2
    assert "not a lattice height" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
