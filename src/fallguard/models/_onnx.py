"""onnxruntime session creation with thread limits suited to a small robot CPU."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import onnxruntime as ort

from fallguard.errors import InputError

# Whether sessions made now let idle worker threads busy-wait (onnxruntime's default).
_spinning: list[bool] = [True]


@contextmanager
def no_spinning() -> Iterator[None]:
    """Sessions made inside this block do not busy-wait between runs.

    Spinning makes one model alone a few ms faster, but when two sessions (detector and
    classifier) and numpy work share 2 cores, the spinning threads of one starve the
    others: ``fallguard.pipeline`` loads its models inside this block (measured whole
    frame 68 -> 43 ms on the paper scene). Added for issue 5.
    """
    _spinning.append(False)
    try:
        yield
    finally:
        _spinning.pop()


def make_session(path: Path, intra_op_threads: int) -> ort.InferenceSession:
    """A CPU session on `path` with `intra_op_threads` worker threads (sequential graph)."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, int(intra_op_threads))
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    if not _spinning[-1]:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own untyped errors on bad files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(path, f"not a loadable ONNX model ({first[:200]})") from exc
