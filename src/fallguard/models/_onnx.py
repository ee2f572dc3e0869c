"""Inference session creation with thread limits suited to a small robot CPU.

float32 and int8 files run on onnxruntime; ``bfloat16`` runs the float32 file on OpenVINO
with bfloat16 inference (``fallguard.models._openvino``). Both give an object with
``get_inputs``, ``get_outputs`` and ``run`` as onnxruntime's ``InferenceSession`` has them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import onnxruntime as ort

from fallguard.errors import InputError
from fallguard.models._openvino import OpenVinoSession

BFLOAT16 = "bfloat16"


def make_session(
    path: Path, intra_op_threads: int, *, allow_spinning: bool = True, precision: str = "float32"
) -> Any:
    """A CPU session on `path` with `intra_op_threads` worker threads (sequential graph).

    ``precision`` "bfloat16": an `OpenVinoSession` with bfloat16 inference on `path`;
    otherwise an onnxruntime session (the file is already the precision's file).

    ``allow_spinning`` False: idle worker threads sleep between runs instead of
    busy-waiting (onnxruntime's default). Spinning makes one model alone a little faster;
    when two sessions and numpy work share the cores (``fallguard.pipeline``), the
    spinning threads of one starve the others.
    """
    if precision == BFLOAT16:
        return OpenVinoSession(path, intra_op_threads, BFLOAT16)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, int(intra_op_threads))
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3
    if not allow_spinning:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own untyped errors on bad files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(path, f"not a loadable ONNX model ({first[:200]})") from exc
