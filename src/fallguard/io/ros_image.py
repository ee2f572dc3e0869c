"""``sensor_msgs/Image`` and ``sensor_msgs/CameraInfo`` to numpy, without cv_bridge.

One piece of code for the bag reader (rosbags messages) and the ROS node (rospy
messages): the field-level functions take the plain message fields (encoding, height,
width, step, is_bigendian, data), and :func:`frame_from_image_msgs` a color and a depth
message of either library, so neither cares which library decoded the message.

Supported encodings
-------------------
- color: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` -> (H, W, 3) uint8 RGB
- depth: ``16UC1`` / ``mono16`` (millimetres), ``32FC1`` (metres) -> (H, W) float32 metres,
  NaN where invalid (0, NaN or inf in the message)

Every problem raises :class:`fallguard.errors.InputError` naming the topic/field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame, depth_size_problem
from fallguard.io.images import decode_image

#: Color encodings: channels per pixel and the RGB channel order within a pixel.
COLOR_ENCODINGS: dict[str, tuple[int, tuple[int, int, int]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}

#: Depth encodings: element type and the factor from stored units to metres.
DEPTH_ENCODINGS: dict[str, tuple[str, float]] = {
    "16UC1": ("u2", 1e-3),  # millimetres (OpenNI / RealSense / Astra convention)
    "mono16": ("u2", 1e-3),
    "32FC1": ("f4", 1.0),  # metres
}


#: The bits of float32 NaN (the quiet NaN numpy writes for ``np.nan``).
_NAN_BITS = np.float32(np.nan).view(np.uint32)
#: Up to this share of invalid depth pixels a boolean-mask store is the faster way to set
#: them to NaN; above it, an OR of NaN's bits over the whole image (the break-even of the
#: two on 640x480 is near 2 %; sensors leave 5-30 % holes, a rendered scene far fewer).
_SCATTER_MAX_SHARE = 1 / 64


def _as_bytes(data: Any) -> np.ndarray:
    """The message's data field as a flat uint8 array (no copy when possible)."""
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8)
    return np.frombuffer(memoryview(data), dtype=np.uint8)


def _rows(
    source: str, data: Any, height: int, width: int, step: int, bytes_per_pixel: int
) -> np.ndarray:
    """The image bytes as an (H, W * bytes_per_pixel) uint8 array, honouring ``step`` padding."""
    if height <= 0 or width <= 0:
        raise InputError(source, f"image size must be positive, got {width}x{height}")
    row_bytes = width * bytes_per_pixel
    if step < row_bytes:
        raise InputError(source, f"step {step} is smaller than width*bytes_per_pixel = {row_bytes}")
    buf = _as_bytes(data)
    if buf.size < step * (height - 1) + row_bytes:
        raise InputError(
            source,
            f"data has {buf.size} bytes, {width}x{height} with step {step} needs {step * height}",
        )
    if buf.size < step * height:  # last row unpadded: pad so the reshape works
        buf = np.concatenate([buf, np.zeros(step * height - buf.size, np.uint8)])
    return buf[: step * height].reshape(height, step)[:, :row_bytes]


def image_to_rgb(
    encoding: str,
    height: int,
    width: int,
    step: int,
    data: Any,
    *,
    source: str = "image",
) -> np.ndarray:
    """A color Image message's fields as an (H, W, 3) uint8 RGB array (a copy)."""
    if encoding not in COLOR_ENCODINGS:
        raise InputError(
            source,
            f"unsupported color encoding {encoding!r} (supported: {', '.join(COLOR_ENCODINGS)})",
        )
    channels, order = COLOR_ENCODINGS[encoding]
    rows = _rows(source, data, height, width, step, channels)
    pixels = np.ascontiguousarray(rows).reshape(height, width, channels)
    if order == (0, 1, 2):
        return np.ascontiguousarray(pixels[:, :, :3])
    # OpenCV reorders channels much faster than numpy fancy indexing (camera rate matters;
    # `fallguard bench recording` times reading a bag frame).
    code = cv2.COLOR_BGR2RGB if channels == 3 else cv2.COLOR_BGRA2RGB
    return cv2.cvtColor(pixels, code)


def image_to_depth_m(
    encoding: str,
    height: int,
    width: int,
    step: int,
    data: Any,
    is_bigendian: bool | int = False,
    *,
    source: str = "depth",
) -> np.ndarray:
    """A depth Image message's fields as (H, W) float32 metres, NaN where invalid."""
    if encoding not in DEPTH_ENCODINGS:
        raise InputError(
            source,
            f"unsupported depth encoding {encoding!r} (supported: {', '.join(DEPTH_ENCODINGS)})",
        )
    kind, to_m = DEPTH_ENCODINGS[encoding]
    dtype = np.dtype((">" if is_bigendian else "<") + kind)
    rows = _rows(source, data, height, width, step, dtype.itemsize)
    values = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    # One pass to metres in float32 (the ROS node converts every frame).
    depth_m: np.ndarray = np.multiply(values, np.float32(to_m), dtype=np.float32)
    if dtype.kind == "u":  # integers: only 0 is invalid
        invalid = values == 0
        count = np.count_nonzero(invalid)
        if count < invalid.size * _SCATTER_MAX_SHARE:
            depth_m[invalid] = np.nan
        elif count:
            # 0 became +0.0 (all bits clear): OR-ing NaN's bits into those pixels gives
            # NaN there and leaves the others alone, in dense passes whose cost does not
            # grow with the holes (a boolean-mask store's does: 3x as much at 15 %).
            bits = depth_m.view(np.uint32)
            np.bitwise_or(bits, np.multiply(invalid, _NAN_BITS, dtype=np.uint32), out=bits)
    else:
        depth_m[~np.isfinite(depth_m) | (depth_m <= 0)] = np.nan
    return depth_m


def encoding_kind(encoding: str) -> str | None:
    """``"color"``, ``"depth"`` or None for an encoding this module cannot read."""
    if encoding in COLOR_ENCODINGS:
        return "color"
    if encoding in DEPTH_ENCODINGS:
        return "depth"
    return None


@dataclass(frozen=True)
class ImageFields:
    """The fields of a ``sensor_msgs/Image`` (without the header) for writing one."""

    encoding: str
    height: int
    width: int
    step: int
    is_bigendian: int
    data: np.ndarray  # flat uint8


def rgb_to_image(rgb: np.ndarray, encoding: str = "rgb8") -> ImageFields:
    """Encode an (H, W, 3) uint8 RGB array as Image fields (``rgb8`` or ``bgr8``)."""
    if encoding not in ("rgb8", "bgr8"):
        raise InputError("encoding", f"can only write rgb8 or bgr8, not {encoding!r}")
    pixels = rgb if encoding == "rgb8" else rgb[:, :, ::-1]
    h, w = rgb.shape[:2]
    data = np.ascontiguousarray(pixels, dtype=np.uint8).reshape(-1)
    return ImageFields(encoding, h, w, w * 3, 0, data)


def depth_to_image(depth_m: np.ndarray, encoding: str = "16UC1") -> ImageFields:
    """Encode (H, W) metres as Image fields: ``16UC1`` (mm, 0 = invalid) or ``32FC1`` (m, NaN)."""
    h, w = depth_m.shape
    if encoding == "16UC1":
        mm = np.nan_to_num(np.asarray(depth_m, dtype=np.float64) * 1000.0, nan=0.0)
        values = np.clip(np.round(mm), 0, np.iinfo(np.uint16).max).astype("<u2")
    elif encoding == "32FC1":
        values = np.asarray(depth_m, dtype="<f4")
    else:
        raise InputError("encoding", f"can only write 16UC1 or 32FC1, not {encoding!r}")
    data = np.ascontiguousarray(values).reshape(-1).view(np.uint8)
    return ImageFields(encoding, h, w, w * values.itemsize, 0, data)


def intrinsics_from_camera_info(
    K: Any,
    width: int,
    height: int,
    D: Any = (),
    *,
    source: str = "camera_info",
) -> CameraIntrinsics:
    """:class:`CameraIntrinsics` from a CameraInfo's ``K`` (row-major 3x3), size and ``D``.

    Raises InputError for an all-zero ``K`` (an uncalibrated camera publishes one).
    """
    k = np.asarray(K, dtype=np.float64).reshape(-1)
    if k.size != 9:
        raise InputError(source, f"K must have 9 elements, got {k.size}")
    if not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
        raise InputError(source, "K has no positive focal length (uncalibrated camera?)")
    if width <= 0 or height <= 0:
        raise InputError(source, f"image size must be positive, got {width}x{height}")
    d = tuple(float(x) for x in np.asarray(D, dtype=np.float64).reshape(-1))
    return CameraIntrinsics(
        fx_px=float(k[0]),
        fy_px=float(k[4]),
        cx_px=float(k[2]),
        cy_px=float(k[5]),
        width_px=int(width),
        height_px=int(height),
        distortion=d if any(d) else (),
    )


def camera_info_fields(intrinsics: CameraIntrinsics) -> dict[str, Any]:
    """The CameraInfo fields (K, P, R, D, size) of a rectified pinhole camera."""
    fx, fy = intrinsics.fx_px, intrinsics.fy_px
    cx, cy = intrinsics.cx_px, intrinsics.cy_px
    d = list(intrinsics.distortion) or [0.0] * 5
    return {
        "height": intrinsics.height_px,
        "width": intrinsics.width_px,
        "distortion_model": "plumb_bob",
        "D": np.asarray(d, dtype=np.float64),
        "K": np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]),
        "R": np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        "P": np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
    }


# -- sensor_msgs/CompressedImage (image_transport "compressed" and "compressedDepth") -------

#: Bytes before the PNG of a compressedDepth message: int32 format, float32 depthParam[2].
COMPRESSED_DEPTH_HEADER_BYTES = 12


def compressed_kind(fmt: str) -> str | None:
    """``"color"``, ``"depth"`` or None for a CompressedImage ``format`` string."""
    f = fmt.lower()
    if "compresseddepth" in f:
        return "depth" if f.startswith(("16uc1", "32fc1", "mono16")) else None
    if "jpeg" in f or "jpg" in f or "png" in f or f in ("", "rgb8", "bgr8"):
        return "color"
    return None


def _decode_checked(buf: np.ndarray, source: str, what: str) -> np.ndarray:
    """:func:`decode_image` of a message's bytes: the header first (size, truncation,
    CRCs), so a lying one is refused before decoding."""
    try:
        return decode_image(buf.tobytes(), source)
    except InputError as exc:
        raise InputError(source, f"cannot decode {what}: {exc.problem}") from None


def compressed_to_rgb(fmt: str, data: Any, *, source: str = "image") -> np.ndarray:
    """A ``compressed`` (JPEG/PNG) color CompressedImage as (H, W, 3) uint8 RGB."""
    if compressed_kind(fmt) != "color":
        raise InputError(source, f"unsupported compressed color format {fmt!r}")
    image = _decode_checked(_as_bytes(data), source, f"the compressed image ({fmt!r})")
    if image.dtype != np.uint8:  # a 16-bit PNG: its high bytes, as OpenCV's IMREAD_COLOR
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    # image_transport compresses bgr8 (the usual case, "... compressed bgr8"); an image
    # stored as "compressed rgb8" already has RGB in OpenCV's BGR slots.
    if "compressed rgb8" in fmt.lower():
        return np.ascontiguousarray(image)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def compressed_depth_to_m(fmt: str, data: Any, *, source: str = "depth") -> np.ndarray:
    """A ``compressedDepth`` (PNG) CompressedImage as (H, W) float32 metres, NaN invalid.

    ``16UC1``: the PNG holds millimetres. ``32FC1``: it holds quantized inverse depth,
    ``value = depthQuantA / depth_m + depthQuantB`` (0 = invalid), with the two
    parameters in the 12-byte header before the PNG.
    """
    f = fmt.lower()
    if compressed_kind(fmt) != "depth" or "rvl" in f:
        raise InputError(source, f"unsupported compressedDepth format {fmt!r} (PNG only)")
    buf = _as_bytes(data)
    if buf.size <= COMPRESSED_DEPTH_HEADER_BYTES:
        raise InputError(source, f"compressedDepth data has only {buf.size} bytes")
    quant_a, quant_b = np.frombuffer(buf[4:COMPRESSED_DEPTH_HEADER_BYTES].tobytes(), "<f4")
    what = f"the compressedDepth PNG ({fmt!r})"
    values = _decode_checked(buf[COMPRESSED_DEPTH_HEADER_BYTES:], source, what)
    if values.ndim != 2 or values.dtype != np.uint16:
        raise InputError(source, f"cannot decode the compressedDepth PNG ({fmt!r})")
    if f.startswith("32fc1"):
        with np.errstate(divide="ignore", invalid="ignore"):
            depth_m: np.ndarray = (quant_a / (values.astype(np.float32) - quant_b)).astype(
                np.float32
            )
        depth_m[values == 0] = np.nan
    else:
        depth_m = values.astype(np.float32) * np.float32(DEPTH_ENCODINGS["16UC1"][1])
    depth_m[~np.isfinite(depth_m) | (depth_m <= 0)] = np.nan
    return depth_m


def depth_to_compressed(depth_m: np.ndarray, encoding: str = "16UC1") -> tuple[str, np.ndarray]:
    """``(format, data)`` of a compressedDepth PNG message (16UC1 mm or 32FC1 inverse depth)."""
    header = np.zeros(3, "<i4")
    if encoding == "16UC1":
        mm = np.nan_to_num(np.asarray(depth_m, np.float64) * 1000.0, nan=0.0)
        values = np.clip(np.round(mm), 0, 65535).astype(np.uint16)
        hdr = header.view(np.uint8)
    elif encoding == "32FC1":
        # compressed_depth_image_transport's defaults: depth_max 10 m, quantization 100.
        depth_max_m, quantization = 10.0, 100.0
        quant_a = np.float32(quantization * (quantization + 1.0))
        quant_b = np.float32(1.0 - quant_a / depth_max_m)
        d = np.asarray(depth_m, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = quant_a / d + quant_b
        v[~np.isfinite(d) | (d <= 0) | (d > depth_max_m)] = 0
        values = np.clip(np.round(v), 0, 65535).astype(np.uint16)
        params = np.array([quant_a, quant_b], "<f4").view(np.uint8)
        hdr = np.concatenate([header[:1].view(np.uint8), params])
    else:
        raise InputError("encoding", f"can only write 16UC1 or 32FC1, not {encoding!r}")
    ok, png = cv2.imencode(".png", values)
    if not ok:
        raise InputError("depth", "PNG encoding failed")
    return f"{encoding}; compressedDepth png", np.concatenate([hdr, png.reshape(-1)])


def rgb_to_compressed(rgb: np.ndarray, fmt: str = "png") -> tuple[str, np.ndarray]:
    """``(format, data)`` of a color CompressedImage (``png`` lossless or ``jpeg``)."""
    ext = {"png": ".png", "jpeg": ".jpg"}.get(fmt)
    if ext is None:
        raise InputError("format", f"can only write png or jpeg, not {fmt!r}")
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise InputError("color", f"{fmt} encoding failed")
    return f"bgr8; {fmt} compressed bgr8", buf.reshape(-1)


# -- whole messages to a Frame (the bag reader and the ROS node) ---------------------------


def _is_compressed(msg: Any) -> bool:
    """A CompressedImage (``format`` and ``data``) rather than an Image (``encoding``...)."""
    return not hasattr(msg, "encoding")


def image_msg_to_rgb(msg: Any, *, source: str = "image") -> np.ndarray:
    """A color Image or CompressedImage message as (H, W, 3) uint8 RGB."""
    if _is_compressed(msg):
        return compressed_to_rgb(msg.format, msg.data, source=source)
    return image_to_rgb(
        msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data, source=source
    )


def image_msg_to_depth_m(msg: Any, *, source: str = "depth") -> np.ndarray:
    """A depth Image or compressedDepth CompressedImage as (H, W) float32 metres, NaN invalid."""
    if _is_compressed(msg):
        return compressed_depth_to_m(msg.format, msg.data, source=source)
    return image_to_depth_m(
        msg.encoding,
        int(msg.height),
        int(msg.width),
        int(msg.step),
        msg.data,
        bool(msg.is_bigendian),
        source=source,
    )


def frame_from_image_msgs(
    color_msg: Any,
    depth_msg: Any | None,
    intrinsics: CameraIntrinsics,
    *,
    frame_id: str,
    timestamp_s: float,
    T_world_camera: np.ndarray | None = None,
    color_source: str = "color",
    depth_source: str = "depth",
    meta: dict[str, object] | None = None,
) -> Frame:
    """A Frame from a color and a registered depth message (rospy or rosbags).

    Parameters
    ----------
    color_msg : sensor_msgs/Image or CompressedImage
    depth_msg : sensor_msgs/Image or compressedDepth CompressedImage, or None (color only)
    intrinsics : CameraIntrinsics of the color camera (its camera_info)
    frame_id, timestamp_s : the frame's name and capture time (seconds)
    T_world_camera : (4, 4) float64 camera pose, or None
    color_source, depth_source : how errors name the messages (topic and stamp)
    meta : stored in ``Frame.meta``

    Raises
    ------
    InputError
        An unsupported encoding or malformed data, a depth image of another size than the
        color image, or a color image of another size than camera_info says.
    """
    color = image_msg_to_rgb(color_msg, source=color_source)
    depth_m = None
    if depth_msg is not None:
        depth_m = image_msg_to_depth_m(depth_msg, source=depth_source)
        problem = depth_size_problem(depth_m.shape, color.shape)
        if problem:
            raise InputError(depth_source, f"{problem} (is the depth registered to color?)")
    if intrinsics.shape != color.shape[:2]:
        raise InputError(
            color_source,
            f"image is {color.shape[1]}x{color.shape[0]} but camera_info says "
            f"{intrinsics.width_px}x{intrinsics.height_px}",
        )
    return Frame(
        color=color,
        depth_m=depth_m,
        intrinsics=intrinsics,
        T_world_camera=T_world_camera,
        timestamp_s=timestamp_s,
        frame_id=frame_id,
        meta=dict(meta or {}),
    )


def frame_from_stamped_msgs(
    color_msg: Any,
    depth_msg: Any,
    intrinsics: CameraIntrinsics,
    *,
    sec: int,
    nanosec: int,
    color_topic: str,
    depth_topic: str,
    source: str,
    camera_frame: str,
    T_world_camera: np.ndarray | None = None,
) -> Frame:
    """A Frame from a ROS node's synchronized pair, named by the color stamp.

    ``sec``, ``nanosec`` is the color header's stamp (rospy's ``secs``/``nsecs``, rclpy's
    ``sec``/``nanosec``): the frame id is ``"sec.nanosec"`` (nine digits), errors name the
    messages ``topic@frame_id``, and ``meta`` records ``source`` (``ros`` or ``ros2``) and
    the camera frame. Raises InputError as :func:`frame_from_image_msgs`.
    """
    frame_id = f"{sec}.{nanosec:09d}"
    return frame_from_image_msgs(
        color_msg,
        depth_msg,
        intrinsics,
        frame_id=frame_id,
        timestamp_s=sec + nanosec / 1e9,  # as rospy's Time.to_sec()
        T_world_camera=T_world_camera,
        color_source=f"{color_topic}@{frame_id}",
        depth_source=f"{depth_topic}@{frame_id}",
        meta={"source": source, "camera_frame": camera_frame},
    )
