#!/usr/bin/env python3
"""A robot controller in Python reading xtiond's detections with the official iceoryx2
binding (`pip install iceoryx2==0.10.0`, the version matching the daemon's crate).

The structures mirror docs/ipc.md byte for byte; the iceoryx2 type names must match the Rust
ones (`xtiond::Detections.v2`, `xtiond::LabelTable`, `xtiond::Status.v2`). The ".v2" is the
detections layout (LAYOUT below) and the status layout: against a daemon with another one, opening the service fails
with iceoryx2's IncompatibleTypes, reported as such.

It follows the daemon as the Rust client does (docs/ipc.md, "Restarts"): no detections and no
status for --silence-ms: "gone"; messages again: "back"; a status with another pid:
"restarted"; and on every restart noticed it takes the label table from a new subscriber.

    python3 examples/python/watch_detections.py [--prefix xtiond] [--root DIR] [--count N]
        [--json] [--silence-ms 1000] [--timeout S]
"""

import argparse
import ctypes
import json
import sys
import time

import iceoryx2 as iox2

MAX_OBJECTS = 64
LABEL_UNCLASSIFIED = -1
LABEL_UNKNOWN = -2
LAYOUT = 2
FRAMES = {0: "camera", 1: "table", 2: "base"}
# The fields of a Detections message that `watch --json` prints as they are, in its order.
SCALAR_FIELDS = ("frame_index", "sequence", "device_timestamp_us", "grab_time_ns",
                 "publish_time_ns", "latency_us", "num_objects", "truncated", "labels_version")


class Object(ctypes.Structure):
    _fields_ = [
        ("track_id", ctypes.c_uint32),
        ("label_id", ctypes.c_int32),
        ("probability", ctypes.c_float),
        ("p_unknown", ctypes.c_float),
        ("passes", ctypes.c_uint32),
        ("position", ctypes.c_float * 3),
        ("yaw", ctypes.c_float),
        ("extents", ctypes.c_float * 3),
        ("box_min", ctypes.c_float * 3),
        ("box_max", ctypes.c_float * 3),
        ("points", ctypes.c_uint32),
        ("pixels", ctypes.c_uint32),
    ]


class Detections(ctypes.Structure):
    _fields_ = [
        ("layout", ctypes.c_uint32),
        ("frame", ctypes.c_uint32),
        ("frame_index", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("device_timestamp_us", ctypes.c_uint64),
        ("grab_time_ns", ctypes.c_uint64),
        ("publish_time_ns", ctypes.c_uint64),
        ("latency_us", ctypes.c_uint32),
        ("num_objects", ctypes.c_uint32),
        ("truncated", ctypes.c_uint32),
        ("labels_version", ctypes.c_uint32),
        ("plane", ctypes.c_float * 4),
        ("output_from_camera", ctypes.c_float * 12),
        ("no_plane", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("objects", Object * MAX_OBJECTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "xtiond::Detections.v2"


class LabelTable(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("names", (ctypes.c_uint8 * 48) * 64),
    ]

    @staticmethod
    def type_name() -> str:
        return "xtiond::LabelTable"

    def names_list(self):
        out = []
        for i in range(min(self.count, 64)):
            raw = bytes(self.names[i])
            out.append(raw.split(b"\0", 1)[0].decode("utf-8", "replace"))
        return out


class Status(ctypes.Structure):
    _fields_ = [
        ("pid", ctypes.c_uint32),
        ("device_state", ctypes.c_uint32),
        ("uptime_ms", ctypes.c_uint64),
        ("frames_in", ctypes.c_uint64),
        ("frames_processed", ctypes.c_uint64),
        ("frames_dropped_pipeline", ctypes.c_uint64),
        ("frames_failed", ctypes.c_uint64),
        ("frames_dropped_device", ctypes.c_uint64),
        ("stalls", ctypes.c_uint64),
        ("reconnects", ctypes.c_uint64),
        ("fps_in", ctypes.c_float),
        ("fps_out", ctypes.c_float),
        ("latency_p50_us", ctypes.c_uint32),
        ("latency_p99_us", ctypes.c_uint32),
        ("copies_per_frame", ctypes.c_uint32),
        ("no_plane", ctypes.c_uint32),
        ("config_version", ctypes.c_uint64),
        ("device", ctypes.c_uint8 * 96),
        ("last_error", ctypes.c_uint8 * 160),
        ("frames_corrupt", ctypes.c_uint64),
        ("frames_produced", ctypes.c_uint64),
        ("reconnect_delay_ms", ctypes.c_uint32),
        ("open_world", ctypes.c_uint32),  # 0 no model, 1 closed (never "unknown"), 2 open
        ("model_sha256", ctypes.c_uint8 * 32),  # of the classify.model file in force (zeros: none)
        ("pose_model_sha256", ctypes.c_uint8 * 32),
        ("pipeline_stuck", ctypes.c_uint32),  # 1: the camera delivers, the pipeline processes nothing
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "xtiond::Status.v2"


def label_name(labels, label_id):
    if label_id == LABEL_UNCLASSIFIED:
        return "unclassified"
    if label_id == LABEL_UNKNOWN:
        return "unknown"
    return labels[label_id] if 0 <= label_id < len(labels) else f"label#{label_id}"


def open_pubsub(node, name, payload):
    return node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload).open()


class Labels:
    """The label table, from a subscriber opened anew on every restart (history 1 hands a new
    subscriber the current table; the old one may have consumed the new daemon's table
    before the restart was noticed). The names are kept meanwhile, but marked stale."""

    def __init__(self, node, prefix):
        self.node, self.name = node, f"{prefix}/labels"
        self.names, self.version, self.fresh = [], 0, False
        self.subscriber = open_pubsub(node, self.name, LabelTable).subscriber_builder().create()

    def reopen(self):
        self.subscriber = open_pubsub(self.node, self.name, LabelTable).subscriber_builder().create()
        self.fresh = False

    def refresh(self):
        while True:
            s = self.subscriber.receive()
            if s is None:
                return
            t = s.payload().contents
            self.names, self.version, self.fresh = t.names_list(), t.version, True

    def ensure(self, version, wait=0.5):
        """Wait (up to `wait` s) for the table a message refers to, from the daemon now running."""
        deadline = time.monotonic() + wait
        while True:
            self.refresh()
            if (self.fresh and self.version >= version) or time.monotonic() >= deadline:
                return
            time.sleep(0.001)


class DaemonWatch:
    """Is the daemon there? The same rules as the Rust client (client/src/client/liveness.rs),
    without its view of dead processes (the Python binding does not say which node a publisher
    belongs to): silence, or no publisher at all (the daemon stopped)."""

    def __init__(self, silence):
        self.silence, self.gone, self.last = silence, None, time.monotonic()
        self.pid, self.last_sequence, self.reopened_unconfirmed = None, None, False
        # The sequence went down (a new daemon) and no status came since: the next status is a
        # restart even if the old daemon was killed before any status of it reached us.
        self.sequence_restarted = False
        # The first pid came from a status after detections without one: if the sequence then
        # goes down, that status was already the new daemon's.
        self.adopted_in_gap = False

    def _activity(self, events):
        self.last = time.monotonic()
        if self.gone is not None:
            self.gone = None
            events.append({"event": "back"})
            return True
        return False

    def on_status(self, pid, events):
        reopen = self._activity(events)
        if (self.pid is not None and self.pid != pid) or (self.pid is None and self.sequence_restarted):
            events.append({"event": "restarted", "pid": pid})
            self.last_sequence = None
            reopen = reopen or not self.reopened_unconfirmed
        self.adopted_in_gap = self.pid is None and self.last_sequence is not None
        self.pid, self.reopened_unconfirmed, self.sequence_restarted = pid, False, False
        return reopen

    def on_detections(self, sequence, events):
        reopen = self._activity(events)
        if self.last_sequence is not None and sequence <= self.last_sequence:
            reopen = True
            if self.pid is not None and self.adopted_in_gap:
                events.append({"event": "restarted", "pid": self.pid})
            else:
                self.sequence_restarted = True
        self.adopted_in_gap = False
        self.last_sequence = sequence
        if reopen:
            self.reopened_unconfirmed = True
        return reopen

    def check(self, publishers, events):
        if self.gone is not None:
            return
        silent = time.monotonic() - self.last
        if silent >= self.silence:
            self.gone = "silent"
        elif silent >= 0.1 and publishers() == 0:
            self.gone = "stopped"
        if self.gone is not None:
            events.append({"event": "gone", "reason": self.gone, "silent_for_ms": round(silent * 1000)})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", default="xtiond")
    ap.add_argument("--root", default=None, help="iceoryx2 root directory (the daemon's ipc.root)")
    ap.add_argument("--count", type=int, default=10, help="detections messages to print")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the daemon to appear")
    ap.add_argument("--silence-ms", type=int, default=1000, help="no message for this long: the daemon is gone")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.default()
    if args.root:
        root = args.root if args.root.endswith("/") else args.root + "/"
        config.global_cfg.root_path = iox2.Path.new(root)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)

    deadline = time.monotonic() + args.timeout
    while True:
        try:
            det_service = open_pubsub(node, f"{args.prefix}/detections", Detections)
            labels = Labels(node, args.prefix)
            break
        except Exception as e:  # the daemon may not be up yet
            if "IncompatibleTypes" in repr(e):
                print(f"cannot open {args.prefix}/detections: the daemon publishes another message "
                      f"layout than this client's {Detections.type_name()} (docs/ipc.md, \"Layout versions\")",
                      file=sys.stderr)
                return 3
            if time.monotonic() > deadline:
                print(f"cannot open {args.prefix}/detections: {e!r} (is xtiond running as this user?)", file=sys.stderr)
                return 2
            time.sleep(0.05)
    subscriber = det_service.subscriber_builder().create()
    event = node.service_builder(iox2.ServiceName.new(f"{args.prefix}/detections")).event().open()
    listener = event.listener_builder().create()
    status_sub, status_retry, status_last = None, 0.0, time.monotonic()
    watch = DaemonWatch(args.silence_ms / 1000.0)

    def emit(rec, text):
        print(json.dumps(rec) if args.json else text, flush=True)

    def poll_status(events):
        nonlocal status_sub, status_retry, status_last
        now = time.monotonic()
        if status_sub is not None and watch.gone is None and now - status_last > 2 * watch.silence:
            # Detections flow but no status for this long (it comes 5 times a second): the
            # subscriber belongs to a status service that a restarted daemon made anew.
            status_sub = None
        if status_sub is None and time.monotonic() >= status_retry:
            status_retry = time.monotonic() + 0.5
            try:  # created by another thread of the daemon than the detections
                status_sub = open_pubsub(node, f"{args.prefix}/status", Status).subscriber_builder().create()
                status_last = time.monotonic()
            except Exception:
                return
        last = None
        while status_sub is not None:
            s = status_sub.receive()
            if s is None:
                break
            last = s.payload().contents.pid
            status_last = time.monotonic()
        if last is not None and watch.on_status(last, events):
            labels.reopen()

    # The label table is published with history 1: it arrives once the daemon has seen us.
    labels.ensure(1, wait=2.0)

    got = 0
    while got < args.count:
        events = []
        poll_status(events)
        sample = subscriber.receive()
        d = None
        if sample is not None:
            d = Detections.from_buffer_copy(sample.payload().contents)
            del sample
            if watch.on_detections(d.sequence, events):
                labels.reopen()
        else:
            watch.check(lambda: det_service.dynamic_config.number_of_publishers, events)
        for e in events:
            text = {"gone": lambda e: f"daemon gone ({e['reason']}, silent for {e['silent_for_ms']} ms)",
                    "back": lambda e: "daemon back",
                    "restarted": lambda e: f"a new daemon, pid {e['pid']}"}[e["event"]](e)
            emit(e, text)
        if d is None:
            listener.timed_wait(iox2.Duration.from_millis(100))
            continue
        if d.layout != LAYOUT:
            print(f"detections layout {d.layout}, this client reads {LAYOUT}", file=sys.stderr)
            return 3
        labels.ensure(d.labels_version)
        objects = []
        for o in d.objects[: min(d.num_objects, MAX_OBJECTS)]:
            objects.append(
                {
                    "track_id": o.track_id,
                    "label_id": o.label_id,
                    "label": label_name(labels.names, o.label_id),
                    "probability": o.probability,
                    "p_unknown": o.p_unknown,
                    "passes": o.passes,
                    "position": list(o.position),
                    "yaw": o.yaw,
                    "extents": list(o.extents),
                    "box_min": list(o.box_min),
                    "box_max": list(o.box_max),
                    "points": o.points,
                    "pixels": o.pixels,
                }
            )
        # The keys of `xtiond watch --json` (docs/ipc.md): the message's field names.
        rec = {"layout": d.layout, "frame": FRAMES.get(d.frame, f"frame#{d.frame}")}
        rec.update((k, getattr(d, k)) for k in SCALAR_FIELDS)
        rec.update({
            "plane": list(d.plane),
            "output_from_camera": list(d.output_from_camera),
            "no_plane": d.no_plane != 0,
            "objects": objects,
        })
        emit(rec, f"frame {d.frame_index}: {len(objects)} objects " + ", ".join(f"{o['label']}#{o['track_id']}" for o in objects))
        got += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
