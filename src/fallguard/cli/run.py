"""``fallguard run SOURCE --out DIR``: a whole recording to a hazard report and history.

SOURCE is anything :func:`fallguard.io.open_source` reads (ROS bag, TUM folder, frame
folder, PCD). Writes into DIR:

- ``detections.jsonl``: one ``fallguard detect`` document per frame, plus ``tracking``
  (the track id of each hazard and the frame's events);
- ``hazards.db``: the SQLite hazard history (``--db`` elsewhere); an existing one is
  continued, as on the robot;
- ``images/NAME.jpg`` with ``--images``: the annotated frames (``--show-ruled-out``);
- with ``--mcap FILE`` a Foxglove MCAP file, with ``--live`` the same channels served
  live (:mod:`fallguard.output.foxglove`), and ``foxglove_layout.json`` to view them;
- ``summary.json``: frames, errors, hazards per severity, tracked hazards, events, speed.

Repeating a run: an ``--out`` that holds a run (``detections.jsonl``) is refused unless
``--resume`` (continue after the last frame committed to the database) or ``--overwrite``
(start again: its files and ``OUT/hazards.db`` are deleted; a ``--db`` outside it is
continued). Each frame's JSON line is written and synced to disk (fsync) before the
frame's database transaction commits (itself synced, ``synchronous=FULL``); the commit also
records the frames read, the lines written and the frame's line. So after a kill or a power
cut the JSONL holds the committed lines and at most a part of one more line, and a resume
makes it agree with the database (:func:`agree_lines`: cut what is beyond, write the last
committed line again where it lags) and skips the committed frames: each frame once, and
the events of an uninterrupted run.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections import Counter
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fallguard.frame import Frame
    from fallguard.naming.cache import NameCache
    from fallguard.pipeline import DetectionResult, Pipeline
    from fallguard.tracking import HazardMap, HazardStore

log = logging.getLogger(__name__)
#: Largest TCP port (``--live-port``; 0 lets the system choose one).
MAX_PORT = 65535


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from fallguard.cli.detect import add_sensor_argument

    parser = subparsers.add_parser(
        "run",
        help="process a recording (bag, TUM, folder): per-frame JSON, hazard history, summary",
        description="Run the detector on every frame of a source, track the hazards in the "
        "world frame, and write detections.jsonl, the hazard history (SQLite) and a summary.",
    )
    parser.add_argument("source", help="ROS bag (.bag, ROS 2 folder), TUM folder, frame folder")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--images", action="store_true", help="also write annotated images")
    parser.add_argument(
        "--show-ruled-out", action="store_true", help="draw ruled-out objects in the images too"
    )
    parser.add_argument("--mcap", help="also write a Foxglove MCAP file here")
    parser.add_argument(
        "--live", action="store_true", help="serve the Foxglove channels on ws://127.0.0.1:PORT"
    )
    parser.add_argument("--live-port", type=int, default=8765, help="port of --live")
    parser.add_argument("--config", help="TOML config: pipeline tables and [tracking]")
    parser.add_argument("--db", help="hazard history database (default OUT/hazards.db)")
    parser.add_argument("--camera", help="camera file or fx,fy,cx,cy,width,height")
    parser.add_argument("--depth-scale", type=float, help="metres per depth-PNG unit")
    add_sensor_argument(parser)
    parser.add_argument("--max-frames", type=int, help="stop after this many frames")
    again = parser.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out after its last frame committed to the database",
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="start the run in --out again: delete its detections, images, summary and "
        "OUT/hazards.db (a --db elsewhere is continued)",
    )
    bag = parser.add_argument_group("ROS bags")
    bag.add_argument("--color-topic", help="color image topic (default: found automatically)")
    bag.add_argument("--depth-topic", help="aligned depth image topic")
    bag.add_argument("--info-topic", help="camera_info topic")
    bag.add_argument("--world-frame", help="TF world frame (default: root of the camera's tree)")
    bag.add_argument("--camera-frame", help="TF camera optical frame (default: image header)")
    bag.add_argument("--max-pair-dt", type=float, help="color/depth pairing tolerance, s")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def open_run_source(args: argparse.Namespace) -> Any:
    """The frame source; ROS bags get the topic/frame options."""
    from fallguard.io import open_source
    from fallguard.io.camera_file import camera_from_spec
    from fallguard.io.rosbag import RosbagSource, is_rosbag

    path = Path(args.source)
    bag_options = {
        "color_topic": args.color_topic,
        "depth_topic": args.depth_topic,
        "info_topic": args.info_topic,
        "world_frame": args.world_frame,
        "camera_frame": args.camera_frame,
    }
    if args.max_pair_dt is not None:
        bag_options["max_pair_dt_s"] = args.max_pair_dt
    given = {k: v for k, v in bag_options.items() if v is not None}
    camera = camera_from_spec(args.camera) if args.camera else None
    if is_rosbag(path) and given:
        intrinsics = camera.intrinsics if camera is not None else None
        return RosbagSource(path, camera=intrinsics, **given)
    if given:
        from fallguard.errors import InputError

        raise InputError(
            path, f"{', '.join('--' + k.replace('_', '-') for k in given)}: only for ROS bags"
        )
    return open_source(path, camera=camera, depth_scale_m=args.depth_scale)


@dataclass
class RunTally:
    """What the processed frames of a run add up to (the ``frames`` part of the summary)."""

    processed: int = 0
    failed: list[str] = field(default_factory=list)
    frames_with_hazards: int = 0
    frames_without_pose: int = 0
    severities: Counter[str] = field(default_factory=Counter)
    pipeline_ms: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """The totals as stored with the run's progress (``--resume`` continues them)."""
        return {
            "processed": self.processed,
            "failed": self.failed,
            "frames_with_hazards": self.frames_with_hazards,
            "frames_without_pose": self.frames_without_pose,
            "severities": dict(self.severities),
            "pipeline_ms": self.pipeline_ms,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunTally:
        return cls(
            processed=int(data.get("processed", 0)),
            failed=[str(f) for f in data.get("failed", [])],
            frames_with_hazards=int(data.get("frames_with_hazards", 0)),
            frames_without_pose=int(data.get("frames_without_pose", 0)),
            severities=Counter(data.get("severities", {})),
            pipeline_ms=float(data.get("pipeline_ms", 0.0)),
        )

    def add(self, frame: Frame, result: DetectionResult) -> None:
        self.pipeline_ms += result.timings_ms.get("total", 0.0)
        self.severities.update(h.severity.value for h in result.hazards)
        self.frames_with_hazards += bool(result.hazards)
        self.frames_without_pose += frame.T_world_camera is None
        self.processed += 1


def open_views(args: argparse.Namespace, semantic_map: Any) -> Any:
    """The Foxglove MCAP writer / live server of ``--mcap`` and ``--live`` (None without)."""
    if not args.mcap and not args.live:
        return None
    from fallguard.output.foxglove import FoxgloveWriter, foxglove_layout

    views = FoxgloveWriter(args.mcap, args.live, port=args.live_port, semantic_map=semantic_map)
    (Path(args.out) / "foxglove_layout.json").write_text(foxglove_layout())
    if args.live:
        print(f"Foxglove live view: open ws://127.0.0.1:{views.port} in Foxglove", file=sys.stderr)
    return views


def lock_out(out: Path) -> Any:
    """An exclusive lock on ``out`` (``out/.lock`` holds the owner's pid): two runs into
    one folder would interleave their JSON lines and double the events."""
    import fcntl

    from fallguard.errors import InputError

    handle = (out / ".lock").open("a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        owner = handle.read().strip() or "unknown"
        handle.close()
        raise InputError(f"--out {out}", f"in use by another fallguard run (pid {owner})") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


@dataclass
class RunStart:
    """Where a run into ``--out`` starts: source frames to skip, the JSON lines kept, the
    totals so far (all zero for a new run)."""

    frames_read: int = 0
    lines_written: int = 0
    tally: RunTally = field(default_factory=RunTally)
    #: What the pipeline and the name cache carry from frame to frame (:func:`carried_state`).
    carried: dict[str, Any] = field(default_factory=dict)


def carried_state(pipeline: Pipeline, names: NameCache) -> dict[str, Any]:
    """What the next frame of a run depends on besides the frame and the tracks: the
    pipeline's floor noise and the names of things (stored with each committed frame)."""
    return {**pipeline.carried_state(), "names": names.to_json()}


def _same_file(a: Path, b: Path) -> bool:
    return a.absolute().resolve() == b.absolute().resolve()


def prepare_out(
    out: Path, db_path: Path, args: argparse.Namespace, store_key: str
) -> tuple[HazardStore, RunStart]:
    """The hazard store and the start of the run, after ``--resume`` / ``--overwrite``
    (called with the ``--out`` lock held)."""
    from fallguard.errors import InputError
    from fallguard.tracking import HazardStore

    jsonl = out / "detections.jsonl"
    if jsonl.exists() and not (args.resume or args.overwrite):
        raise InputError(
            f"--out {out}",
            "holds a previous run (detections.jsonl): --resume continues it, "
            "--overwrite starts it again",
        )
    if args.overwrite:
        for name in ("detections.jsonl", "summary.json", "foxglove_layout.json"):
            (out / name).unlink(missing_ok=True)
        for image in (out / "images").glob("*.jpg"):
            image.unlink()
        if _same_file(db_path.parent, out):
            for suffix in ("", "-wal", "-shm"):
                Path(f"{db_path}{suffix}").unlink(missing_ok=True)
    store = HazardStore(db_path)
    if args.overwrite:
        store.forget_run(store_key)
    progress = store.run_progress(store_key) if args.resume else None
    if progress is None:
        if args.resume and jsonl.exists() and jsonl.stat().st_size:
            raise InputError(
                f"--resume {out}",
                f"no progress of this run in {db_path} (another --db?); --overwrite starts again",
            )
        jsonl.write_text("")
        _sync_folder(out)  # the new file's entry survives a power cut
        return store, RunStart()
    agree_lines(jsonl, progress.lines_written, progress.last_line)
    if args.mcap:
        log.warning("--resume: %s holds only the frames of this resumed part", args.mcap)
    return store, RunStart(
        progress.frames_read,
        progress.lines_written,
        RunTally.from_json(progress.tally),
        progress.pipeline_state,
    )


def _sync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def agree_lines(path: Path, n_lines: int, last_line: str | None) -> None:
    """Make the JSONL ``path`` hold exactly the ``n_lines`` lines the database committed.

    Lines beyond them (a frame written but not committed, or a part of a line) are cut:
    that frame is processed again. The last committed line is written again from the
    database (``last_line``), so a JSONL that lags the database by that line, or whose last
    line was cut, is repaired; without ``last_line`` (a database written before it was
    stored) the file must hold all ``n_lines`` lines. The result is synced to disk.

    Raises
    ------
    InputError
        If the file lacks a committed line that the database cannot give back.
    """
    from fallguard.errors import InputError

    keep = n_lines - 1 if n_lines and last_line is not None else n_lines
    with path.open("rb+") as f:
        for i in range(keep):
            if not f.readline().endswith(b"\n"):
                raise InputError(
                    path, f"has {i} complete lines, the database committed {n_lines} frames"
                )
        end = f.tell()
        f.seek(end)
        f.truncate(end)
        if keep < n_lines:
            assert last_line is not None
            f.write(last_line.encode("utf-8") + b"\n")
        f.flush()
        os.fsync(f.fileno())


def run(args: argparse.Namespace) -> int:
    from fallguard.cli._checks import depth_scale, frame_count, output_file, output_folder
    from fallguard.config_file import apply_overrides
    from fallguard.errors import InputError
    from fallguard.pipeline import Pipeline
    from fallguard.runconfig import load_run_config
    from fallguard.runtime import tune_process
    from fallguard.tracking import HazardMap

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    out = output_folder(args.out, "--out")
    frame_count(args.max_frames)
    args.depth_scale = depth_scale(args.depth_scale)
    if args.live and not 0 <= args.live_port <= MAX_PORT:
        raise InputError("--live-port", f"must be a TCP port 0-{MAX_PORT}, got {args.live_port}")
    pipeline_config, tracking_config = load_run_config(args.config)
    if args.sensor:
        pipeline_config = apply_overrides(
            pipeline_config, {"depth.sensor": args.sensor}, "--sensor"
        )
    db_path = output_file(args.db or tracking_config.db_path or out / "hazards.db", "--db")
    if args.mcap:
        output_file(args.mcap, "--mcap")
    if args.images:
        output_folder(out / "images", "--images")
    source = open_run_source(args)
    out.mkdir(parents=True, exist_ok=True)
    lock = lock_out(out)  # held until the process ends
    if args.images:
        (out / "images").mkdir(exist_ok=True)
    store_key = str(out.absolute().resolve())
    store, start = prepare_out(out, db_path, args, store_key)
    hazard_map = HazardMap(tracking_config, store)
    pipeline = Pipeline(pipeline_config)
    total = len(source) if args.max_frames is None else min(len(source), args.max_frames)
    if total > 1:  # one frame pays only its own shapes' set-up: no gain in all of them
        pipeline.warm_up()
    tune_process()  # the gc freeze covers the loaded models

    t_start = time.perf_counter()
    views = open_views(args, pipeline.semantic_map)
    try:
        tally = process_frames(
            source, pipeline, hazard_map, out, total, args, views, start, store_key
        )
    finally:
        if views is not None:
            views.close()
    elapsed_s = time.perf_counter() - t_start
    summary = run_summary(source, out, db_path, tally, hazard_map, store, elapsed_s)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    store.close()
    lock.close()
    _print_summary(summary)
    return 0 if tally.processed or not total else 1


def process_frames(
    source: Any,
    pipeline: Pipeline,
    hazard_map: HazardMap,
    out: Path,
    total: int,
    args: argparse.Namespace,
    views: Any = None,
    start: RunStart | None = None,
    store_key: str | None = None,
) -> RunTally:
    """Up to ``total`` frames through the pipeline and the hazard map, into
    ``out/detections.jsonl`` (and ``out/images/`` with ``--images``, the Foxglove
    ``views`` when given), from ``start`` on.

    Per frame: the hazard map's update and the run's progress (under ``store_key``) are
    one database transaction, and the frame's JSON line is synced to disk before it commits.
    """
    from tqdm import tqdm

    from fallguard.naming.cache import NameCache
    from fallguard.output.annotate import write_annotated
    from fallguard.output.tracked import add_run_fields

    start = start or RunStart()
    store = hazard_map.store
    tally, lines = start.tally, start.lines_written
    key = store_key or str(out.absolute().resolve())
    # Each thing classified once, not per frame; a resume continues the names and the
    # pipeline's floor noise where the committed frame left them.
    names = NameCache.from_json(pipeline.config.naming, start.carried.get("names", {}))
    pipeline.restore_state(start.carried)
    with (
        (out / "detections.jsonl").open("a") as jsonl,
        tqdm(
            total=total, initial=tally.processed, unit="frame", disable=args.quiet, file=sys.stderr
        ) as bar,
    ):
        for n_read, frame in enumerate(source.iter_frames(skip_bad=True), start=1):
            if n_read <= start.frames_read:
                continue  # committed by the run that is resumed
            if tally.processed >= total:
                break
            try:
                result = pipeline.process(frame, names=names)
            except Exception as exc:  # one bad frame never stops a run
                tally.failed.append(f"{frame.frame_id}: {type(exc).__name__}: {exc}")
                log.warning("frame %s failed: %s: %s", frame.frame_id, type(exc).__name__, exc)
                if store is not None:
                    store.record_run(key, n_read, lines, tally.to_json())
                bar.update(1)
                continue
            with store.transaction() if store is not None else nullcontext():
                update = hazard_map.update(result.hazards, frame, result.floor)
                doc = result.to_json()
                doc["tracking"] = update.to_json(pose_known=frame.T_world_camera is not None)
                add_run_fields(doc, update.track_ids, frame.T_world_camera)
                line = json.dumps(doc)
                jsonl.write(line + "\n")
                jsonl.flush()
                # On disk before the frame commits: after a kill or a power cut the JSONL
                # leads the database by at most this line, which a resume cuts.
                os.fsync(jsonl.fileno())
                lines += 1
                tally.add(frame, result)
                if store is not None:
                    store.record_run(
                        key, n_read, lines, tally.to_json(), line, carried_state(pipeline, names)
                    )
            if views is not None:
                views.log_frame(frame, doc)
            if args.images:
                image_path = str(out / "images" / f"{frame.frame_id}.jpg")
                write_annotated(image_path, frame.color, result, args.show_ruled_out, doc)
            bar.update(1)
            bar.set_postfix(hazards=len(result.hazards), tracked=len(hazard_map.confirmed))
    return tally


def run_summary(
    source: Any,
    out: Path,
    db_path: Path,
    tally: RunTally,
    hazard_map: HazardMap,
    store: HazardStore,
    elapsed_s: float,
) -> dict[str, Any]:
    """The ``summary.json`` document of a run."""
    source_errors = [str(e) for e in getattr(source, "errors", [])]
    processed = tally.processed
    return {
        "source": source.describe(),
        "out": str(out),
        "database": str(db_path),
        "frames": {
            "in_source": len(source),
            "processed": processed,
            "bad_input": len(source_errors),
            "failed": len(tally.failed),
            "with_hazards": tally.frames_with_hazards,
            "without_pose": tally.frames_without_pose,
        },
        "detections_by_severity": dict(tally.severities),
        "tracked_hazards": [t.to_json() for t in hazard_map.confirmed],
        "tentative_hazards": sum(not t.confirmed for t in hazard_map.tracks),
        "events": store.counts(),
        "speed": {
            "wall_s": round(elapsed_s, 2),
            "frames_per_s": round(processed / elapsed_s, 2) if elapsed_s > 0 else None,
            "pipeline_ms_per_frame": round(tally.pipeline_ms / processed, 1) if processed else None,
        },
        "errors": (source_errors + tally.failed)[:50],
    }


def _print_summary(s: dict[str, Any]) -> None:
    f = s["frames"]
    print(
        f"{f['processed']} of {f['in_source']} frames processed "
        f"({f['bad_input']} bad input, {f['failed']} failed), "
        f"{f['with_hazards']} with hazards; "
        f"{s['speed']['frames_per_s']} frames/s"
    )
    if f["without_pose"]:
        print(
            f"{f['without_pose']} frames had no camera pose: their hazards have no world "
            "position and are not tracked"
        )
    tracked = s["tracked_hazards"]
    print(f"{len(tracked)} confirmed hazards (history in {s['database']}):")
    for t in tracked:
        x, y, z = t["position_world"]
        print(
            f"  #{t['track_id']} {t['label']} [{t['category']}] {t['severity']} "
            f"at ({x:.2f}, {y:.2f}, {z:.2f}) m, seen {t['seen_count']}x"
        )
    e = s["events"]
    print(
        f"events: {e['appeared']} appeared, {e['confirmed']} confirmed, "
        f"{e['severity_changed']} severity changes, {e['cleared']} cleared"
    )
    print(f"wrote {s['out']}/detections.jsonl and summary.json")
