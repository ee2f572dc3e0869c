"""`fallguard detect2d`, `fallguard classify` and `fallguard bench models` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from fallguard.cli import main
from fallguard.models.sample_images import chelsea_frame


@pytest.fixture()
def chelsea_png(tmp_path: Path) -> Path:
    path = tmp_path / "chelsea.png"
    cv2.imwrite(str(path), chelsea_frame().rgb[:, :, ::-1])
    return path


def test_detect_json(chelsea_png: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["detect2d", str(chelsea_png), "--json", "--score-threshold", "0.4"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["detector"] == "nanodet"
    assert [d["class_name"] for d in out["detections"]] == ["cat"]
    x0, y0, x1, y1 = out["detections"][0]["box_px"]
    assert x0 < 200 and x1 > 420 and y0 < 170 and y1 > 300


def test_classify_text(chelsea_png: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["classify", str(chelsea_png), "--top-k", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{chelsea_png}:" and out[1].split()[1].startswith("n0212")


def test_detect_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["detect2d", str(tmp_path / "none.png")]) == 2
    assert "none.png" in capsys.readouterr().err
    assert main(["detect2d", "x.png", "--detector", "darknet", "--model", "no.cfg"]) == 2
    assert "no.cfg: darknet cfg file does not exist" in capsys.readouterr().err


def test_bench_models_reports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    args = ["bench", "models", "--repeats", "1", "--warmup", "0", "--no-darknet", "--json"]
    assert main([*args, "--out", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep == json.loads(out.read_text())
    rows = {r["what"]: r for r in rep["results"]}
    assert rep["benchmark"] == "models" and rep["machine"]["cores"] >= 1
    from fallguard.models.paths import resolve_precision

    precision = resolve_precision("auto")
    frame = rows[f"nanodet detect ({precision}), 640x480 frame (pre+fwd+decode)"]
    assert frame["n"] == 1 and frame["min_ms"] <= frame["median_ms"] <= frame["max_ms"]
    assert frame["target_ms"] == 25.0 and isinstance(frame["meets_target"], bool)
    assert any("skipped" in r for r in rep["results"])
