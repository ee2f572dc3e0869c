"""A noisier depth camera's frame (`fallguard.io.noisier`) and the depth path on it
(``fallguard eval real --add-depth-noise``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fallguard.cli import main
from fallguard.errors import InputError
from fallguard.eval.real_floor import default_folders, evaluate
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.noisier import ExtraDepthNoise, add_depth_noise, correlated_normal

K = CameraIntrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)


def _two_walls() -> Frame:
    """Left half 1 m away, right half 2 m, a band of invalid depth between."""
    depth = np.full((240, 320), 1.0, np.float32)
    depth[:, 160:] = 2.0
    depth[:, 150:170] = np.nan
    color = np.full((240, 320, 3), 90, np.uint8)
    return Frame(color=color, depth_m=depth, intrinsics=K, frame_id="walls")


def test_the_added_error_grows_with_the_square_of_the_distance() -> None:
    frame = _two_walls()
    noisy = add_depth_noise(frame, ExtraDepthNoise(0.01, window_px=1))
    err = noisy.depth_m - frame.depth_m
    near, far = err[:, :150], err[:, 170:]
    assert np.std(near) == pytest.approx(0.01 * 1.0**2, rel=0.05)
    assert np.std(far) == pytest.approx(0.01 * 2.0**2, rel=0.05)
    assert abs(float(np.mean(far))) < 0.002  # no bias
    # invalid stays invalid, valid stays valid; the colour and the rest untouched
    assert np.isnan(noisy.depth_m[:, 150:170]).all()
    assert np.isfinite(noisy.depth_m[:, :150]).all() and np.isfinite(noisy.depth_m[:, 170:]).all()
    assert noisy.color is frame.color and noisy.intrinsics == frame.intrinsics
    assert noisy.depth_m.dtype == np.float32


def test_the_window_correlates_neighbours_and_keeps_unit_variance() -> None:
    for window, low, high in ((1, -0.05, 0.05), (7, 0.75, 0.95)):
        field = correlated_normal((300, 300), window, seed=3)
        assert np.std(field) == pytest.approx(1.0, rel=0.08)
        lag1 = np.corrcoef(field[:, :-1].ravel(), field[:, 1:].ravel())[0, 1]
        assert low < lag1 < high, (window, lag1)


def test_the_same_frame_gets_the_same_error_and_another_seed_another() -> None:
    frame = _two_walls()
    a = add_depth_noise(frame, ExtraDepthNoise(0.004))
    b = add_depth_noise(frame, ExtraDepthNoise(0.004))
    c = add_depth_noise(frame, ExtraDepthNoise(0.004, seed=1))
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    assert not np.array_equal(a.depth_m[:, :150], c.depth_m[:, :150])
    assert add_depth_noise(frame, ExtraDepthNoise(0.0)) is frame


@pytest.mark.parametrize(
    ("k", "window", "problem"),
    [
        (-0.001, 7, "k must be a finite number >= 0"),
        (float("nan"), 7, "finite"),
        (0.002, 0, ">= 1"),
    ],
)
def test_bad_settings_are_one_line_errors(k: float, window: int, problem: str) -> None:
    with pytest.raises(InputError, match=problem):
        ExtraDepthNoise(k, window)


def test_the_command_refuses_a_negative_error(capsys) -> None:
    assert main(["eval", "real", "--add-depth-noise", "-0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "k must be a finite number >= 0" in err[0]


@pytest.mark.shared
def test_no_false_alarm_burst_with_twice_the_noise_of_a_d415(shared_data: Path) -> None:
    # The noise thresholds are measured on each frame's floor: with a stereo error of
    # about the D415's own added (k 0.002 per metre) on every annotated set, nothing is
    # reported where nothing is, in ripples of the matching window's size or of a floor's
    # slow waves alike.
    for window in (7, 31):
        noise = ExtraDepthNoise(0.002, window)
        report = evaluate(default_folders(shared_data), depth_noise=noise)
        assert report["extra_depth_noise"]["k_per_m"] == 0.002
        for s in report["sets"]:
            assert s["total"]["false_per_frame"] <= 0.4, (window, s["name"])
        assert report["total"]["recall"] >= 0.85, window


@pytest.mark.shared
def test_no_floor_in_view_gives_no_high_hazard_on_the_desk(shared_data: Path) -> None:
    # With 4x a stereo camera's error the TUM office frame has no floor plane (seed 2):
    # the bottles and cups on its desk, of unknown height above the floor, are told
    # about (moderate) but raise no alarm.
    report = evaluate([shared_data / "tum"], depth_noise=ExtraDepthNoise(0.008, 7, seed=2))
    (frame,) = report["sets"][0]["frames"]
    assert not frame["floor"]["found"]
    assert frame["false_alarms"] >= 5 and frame["false_high"] == 0
    assert {v["severity"] for v in frame["verdicts"] if v["outcome"] == "false"} == {"moderate"}
