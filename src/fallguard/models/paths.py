"""Where the bundled model files live.

The ONNX models are committed under ``models/`` at the repository root (not package data:
they are large and rebuilt by tools/). An editable install finds them next to ``src/``;
``FALLGUARD_MODELS_DIR`` points elsewhere (e.g. an installed robot image).
"""

from __future__ import annotations

import os
from pathlib import Path

from fallguard.errors import InputError

MODELS_DIR_ENV = "FALLGUARD_MODELS_DIR"
_REPO_MODELS = Path(__file__).resolve().parents[3] / "models"


def models_dir() -> Path:
    """The folder holding the bundled models (env override first, then the repository)."""
    env = os.environ.get(MODELS_DIR_ENV)
    return Path(env) if env else _REPO_MODELS


def bundled_model(filename: str) -> Path:
    """Path of a bundled model file, or InputError saying where it was looked for."""
    path = models_dir() / filename
    if not path.is_file():
        raise InputError(
            path,
            f"bundled model is missing (set {MODELS_DIR_ENV} or rebuild it with tools/, "
            "see tools/README.md)",
        )
    return path


#: Numeric precisions of the bundled models: the float32 original, its INT8 static
#: quantization (``tools/quantize_models.py``), bfloat16 inference of the float32 file on
#: OpenVINO (CPUs with native bfloat16 only), and ``mixed`` (classifier only): bfloat16
#: with the unsure crops run again in float32 (``fallguard.models.classifier``). All are
#: checked by ``fallguard eval quantization``.
PRECISIONS = ("float32", "int8", "bfloat16", "mixed")
#: A precision setting that picks a model's checked reduced precision where the CPU has
#: native bfloat16, else float32.
AUTO_PRECISION = "auto"
#: Precisions that run the float32 file (the runtime changes the arithmetic, not the file).
FLOAT32_FILE_PRECISIONS = ("float32", "bfloat16", "mixed")
INT8_SUFFIX = ".int8"
#: The defaults: a reduced precision only where it agrees with float32 and pays
#: (``models/README.md``: ``fallguard eval quantization``, ``fallguard bench pipeline``).
#: "auto" is bfloat16 for NanoDet (box F1 1.000) and mixed for the classifier (top-1
#: 0.989; bfloat16 alone gives 0.934 < 0.95); INT8 fails for both.
DEFAULT_NANODET_PRECISION = AUTO_PRECISION
DEFAULT_CLASSIFIER_PRECISION = AUTO_PRECISION


def resolve_precision(precision: str, reduced: str = "bfloat16") -> str:
    """`precision` with ``"auto"`` replaced by `reduced` (the model's checked reduced
    precision) when OpenVINO is installed and the CPU has native bfloat16 (Intel AMX or
    AVX-512 BF16), else by ``"float32"``; InputError for an unknown precision."""
    from fallguard.models._openvino import native_bfloat16

    if precision == AUTO_PRECISION:
        return reduced if native_bfloat16() else "float32"
    if precision not in PRECISIONS:
        choices = (*PRECISIONS, AUTO_PRECISION)
        raise InputError("precision", f"unknown precision {precision!r} (choose from {choices})")
    return precision


def runnable_precisions(filename: str, classifier: bool = False) -> list[str]:
    """The precisions of bundled model `filename` that run here: float32; int8 when its
    INT8 file is bundled; bfloat16 (and mixed, for the `classifier`) on a CPU with native
    bfloat16."""
    from fallguard.models._openvino import native_bfloat16

    out = ["float32"]
    if (models_dir() / precision_file(filename, "int8")).is_file():
        out.append("int8")
    if native_bfloat16():
        out += ["bfloat16", "mixed"] if classifier else ["bfloat16"]
    return out


def precision_file(filename: str, precision: str) -> str:
    """The bundled file name of `filename` (the float32 model) in `precision`.

    ``precision_file("nanodet.onnx", "int8") == "nanodet.int8.onnx"``; InputError for an
    unknown precision.
    """
    precision = resolve_precision(precision)
    if precision in FLOAT32_FILE_PRECISIONS:
        return filename
    stem, dot, ext = filename.rpartition(".")
    return f"{stem}{INT8_SUFFIX}{dot}{ext}"


def existing_file(path: str | Path, what: str) -> Path:
    """`path` as a Path if it is a readable file, else InputError naming it."""
    p = Path(path)
    if not p.is_file():
        raise InputError(p, f"{what} file does not exist")
    return p
