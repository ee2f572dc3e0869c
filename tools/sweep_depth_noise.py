"""The annotated real frames with a noisier depth camera's error added: a Markdown table.

Runs ``fallguard eval real`` (`fallguard.eval.real_floor.evaluate`) on every annotated set
of ../shared/data with the stereo-like error of `fallguard.io.noisier` added, for each
error size ``k`` (sigma = k z^2), correlation window and seed, and prints per set the things
found (summed over the seeds) and the false hazards per frame, all and ``high`` (means over
the seeds). The README's table of the depth path on noisier cameras is its output.

Run from the repository root::

    .venv/bin/python tools/sweep_depth_noise.py [--k 0.002 0.004 0.008] [--windows 7 31]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from fallguard.eval.real_floor import DEFAULT_DATA, default_folders, evaluate  # noqa: E402
from fallguard.io.noisier import ExtraDepthNoise  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=float, nargs="+", default=[0.002, 0.004, 0.008])
    parser.add_argument("--windows", type=int, nargs="+", default=[7, 31])
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per setting")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    folders = default_folders(args.data)
    rows = [("none", None)] + [
        (f"k {k}, window {w} px", (k, w)) for w in args.windows for k in args.k
    ]
    names: list[str] = []
    lines = []
    for title, setting in rows:
        seeds = [0] if setting is None else list(range(args.seeds))
        found: dict[str, list[int]] = {}
        false: dict[str, list[float]] = {}
        high: dict[str, list[float]] = {}
        for seed in seeds:
            noise = None if setting is None else ExtraDepthNoise(setting[0], setting[1], seed)
            report = evaluate(folders, depth_noise=noise)
            for s in report["sets"]:
                t = s["total"]
                found.setdefault(s["name"], [0, 0])
                found[s["name"]][0] += t["found"]
                found[s["name"]][1] += t["targets"]
                false.setdefault(s["name"], []).append(t["false_per_frame"])
                high.setdefault(s["name"], []).append(t["false_high_per_frame"])
        names = names or list(found)
        cells = []
        for name in names:
            f, n = found[name]
            mean_false = sum(false[name]) / len(false[name])
            mean_high = sum(high[name]) / len(high[name])
            cells.append(f"{f} / {n}, {mean_false:.2f} ({mean_high:.2f})")
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
        print(lines[-1], file=sys.stderr, flush=True)
    print("| added error | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
