"""OpenVINO sessions on the bundled ONNX files, with bfloat16 inference where the CPU has it.

On CPUs with native bfloat16 matrix units (Intel AMX or AVX-512 BF16) OpenVINO runs the
float32 graphs with bfloat16 weights and activations: NanoDet about 1.6x and the classifier
about 2x faster than onnxruntime float32 on a 2-core Sapphire Rapids host. The results are
not bit-identical with float32; ``fallguard eval quantization --precision bfloat16``
measures their agreement against the same checks as INT8.

:class:`OpenVinoSession` has the three methods of an onnxruntime ``InferenceSession`` that
the model adapters use (``get_inputs``, ``get_outputs``, ``run``), so one adapter serves
both runtimes.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fallguard.errors import InputError

#: OpenVINO's name of the CPU's native bfloat16 capability.
BF16_CAPABILITY = "BF16"
#: OpenVINO element types as onnxruntime spells them in ``NodeArg.type``.
_ORT_TYPE_NAMES = {"f32": "tensor(float)", "i32": "tensor(int32)", "i64": "tensor(int64)"}


@dataclass(frozen=True)
class TensorInfo:
    """Name, shape (str for a dynamic dimension, as onnxruntime gives it) and element type
    (onnxruntime's spelling, e.g. ``tensor(float)``) of a graph input or output."""

    name: str
    shape: list[int | str]
    type: str


def openvino_available() -> bool:
    """Whether the ``openvino`` package imports."""
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _core() -> Any:
    import openvino as ov

    return ov.Core()


@functools.cache
def native_bfloat16() -> bool:
    """Whether OpenVINO reports native bfloat16 on this CPU (False without openvino)."""
    if not openvino_available():
        return False
    return BF16_CAPABILITY in _core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


def _info(port: Any) -> TensorInfo:
    shape: list[int | str] = [
        d.get_length() if d.is_static else f"dim{i}" for i, d in enumerate(port.get_partial_shape())
    ]
    names = port.get_names()
    name = port.get_any_name() if names else ""
    et = port.get_element_type().get_type_name()
    return TensorInfo(name, shape, _ORT_TYPE_NAMES.get(et, f"tensor({et})"))


class OpenVinoSession:
    """One compiled model on the CPU plugin, latency-tuned, with `threads` inference threads.

    Parameters
    ----------
    path : an ONNX file.
    threads : CPU threads of one inference (``INFERENCE_NUM_THREADS``).
    precision : "bfloat16" or "float32": OpenVINO's ``INFERENCE_PRECISION_HINT``.
        bfloat16 on a CPU without native bfloat16 is refused (it would be emulated, slower).
    """

    def __init__(self, path: Path, threads: int, precision: str = "bfloat16") -> None:
        if not openvino_available():
            raise InputError("precision", f"{precision} needs the openvino package")
        hints = {"bfloat16": "bf16", "float32": "f32"}
        if precision not in hints:
            raise InputError("precision", f"OpenVINO runs bfloat16 or float32, not {precision!r}")
        if precision == "bfloat16" and not native_bfloat16():
            raise InputError("precision", "bfloat16: this CPU has no native bfloat16 (AMX / BF16)")
        core = _core()
        try:
            model = core.read_model(str(path))
        except Exception as exc:  # OpenVINO raises RuntimeError subclasses with long texts
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(path, f"not a loadable ONNX model ({first[:200]})") from exc
        self.precision = precision
        self._compiled = core.compile_model(
            model,
            "CPU",
            {
                "PERFORMANCE_HINT": "LATENCY",
                "INFERENCE_NUM_THREADS": max(1, int(threads)),
                "INFERENCE_PRECISION_HINT": hints[precision],
                "NUM_STREAMS": 1,
            },
        )
        self._request = self._compiled.create_infer_request()
        self._inputs = [_info(p) for p in self._compiled.inputs]
        self._outputs = [_info(p) for p in self._compiled.outputs]
        self._output_index = {o.name: i for i, o in enumerate(self._outputs)}

    def get_inputs(self) -> list[TensorInfo]:
        return list(self._inputs)

    def get_outputs(self) -> list[TensorInfo]:
        return list(self._outputs)

    def run(
        self, output_names: Sequence[str] | None, feeds: Mapping[str, np.ndarray]
    ) -> list[np.ndarray]:
        """The outputs named (all, in graph order, for None) for the inputs `feeds`; copies,
        so a later run does not overwrite them."""
        result = self._request.infer({k: np.ascontiguousarray(v) for k, v in feeds.items()})
        values = [np.array(result[port]) for port in self._compiled.outputs]
        if output_names is None:
            return values
        try:
            return [values[self._output_index[n]] for n in output_names]
        except KeyError as exc:
            raise InputError("output_names", f"no output {exc.args[0]!r}") from None
