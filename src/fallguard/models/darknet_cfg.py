"""Darknet ``.cfg`` parsing and ``.weights`` files of the right size with generated numbers.

No YOLO weights can be downloaded here, yet the cost of the paper's YOLOv3-spp does not depend
on the weight values; `write_generated_weights` writes a file OpenCV's Darknet importer loads
(header + exactly the float32 count the cfg needs), so the real cfg can be run and timed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fallguard.errors import InputError

# Darknet weights header: major, minor, revision (int32), then images seen (int64 from 0.2 on).
WEIGHTS_VERSION = (0, 2, 0)
HEADER_BYTES = 3 * 4 + 8


@dataclass
class CfgSection:
    """One ``[type]`` block of a darknet cfg with its ``key=value`` options (strings)."""

    kind: str
    options: dict[str, str] = field(default_factory=dict)

    def int(self, key: str, default: int) -> int:
        return int(self.options.get(key, default))


def parse_cfg(path: str | Path) -> list[CfgSection]:
    """Sections of a darknet cfg in file order (comments and blank lines dropped)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(p, f"cannot read darknet cfg ({exc.strerror})") from exc
    sections: list[CfgSection] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise InputError(f"{p}:{lineno}", f"bad section header {line!r}")
            sections.append(CfgSection(line[1:-1].strip()))
        elif "=" in line and sections:
            key, value = line.split("=", 1)
            sections[-1].options[key.strip()] = value.strip()
        else:
            raise InputError(f"{p}:{lineno}", f"cannot parse {line!r}")
    if not sections or sections[0].kind not in ("net", "network"):
        raise InputError(p, "darknet cfg must start with a [net] section")
    return sections


def net_input_size(sections: list[CfgSection]) -> tuple[int, int]:
    """(width, height) of the [net] section."""
    net = sections[0]
    return net.int("width", 416), net.int("height", 416)


def conv_layer_shapes(sections: list[CfgSection]) -> list[tuple[int, int, int, int, bool]]:
    """Per convolutional layer: (filters, in_channels per group, size, groups, batch_norm).

    Tracks channel counts through route/shortcut/upsample/maxpool/yolo layers.
    """
    channels: list[int] = []  # output channels of each layer (index = layer number)
    c_in = sections[0].int("channels", 3)
    convs = []
    for s in sections[1:]:
        if s.kind == "convolutional":
            n, size, groups = s.int("filters", 1), s.int("size", 1), s.int("groups", 1)
            convs.append((n, c_in // groups, size, groups, s.int("batch_normalize", 0) == 1))
            c_out = n
        elif s.kind == "route":
            idx = [int(v) for v in s.options["layers"].split(",")]
            here = len(channels)
            c_out = sum(channels[i if i >= 0 else here + i] for i in idx)
        elif s.kind in ("shortcut", "upsample", "maxpool", "yolo", "region", "dropout"):
            c_out = c_in
        else:
            raise InputError(f"[{s.kind}]", "darknet layer type not supported for weights sizing")
        channels.append(c_out)
        c_in = c_out
    return convs


def weights_float_count(sections: list[CfgSection]) -> int:
    """Number of float32 values a ``.weights`` file for this cfg holds after its header."""
    total = 0
    for n, c, size, _, bn in conv_layer_shapes(sections):
        total += n * (4 if bn else 1) + n * c * size * size
    return total


def write_generated_weights(cfg: str | Path, out: str | Path, seed: int = 0) -> Path:
    """Write a ``.weights`` file for `cfg` filled with generated numbers.

    Convolution kernels are He-scaled normal draws (keeping activations of a deep net in a
    sane range), biases small, batch-norm statistics neutral (scale 1, mean 0, variance 1).
    The detections it gives are meaningless; load, forward cost and decoding are real.
    """
    sections = parse_cfg(cfg)
    rng = np.random.default_rng(seed)
    parts = []
    for n, c, size, _, bn in conv_layer_shapes(sections):
        fan_in = c * size * size
        parts.append(rng.normal(0.0, 0.01, n))  # biases
        if bn:
            parts += [np.ones(n), np.zeros(n), np.ones(n)]  # scales, rolling mean, variance
        parts.append(rng.normal(0.0, np.sqrt(1.0 / fan_in), n * fan_in))
    body = np.concatenate(parts).astype("<f4")
    out_path = Path(out)
    with out_path.open("wb") as f:
        f.write(np.array(WEIGHTS_VERSION, dtype="<i4").tobytes())
        f.write(np.array([0], dtype="<i8").tobytes())
        f.write(body.tobytes())
    return out_path
