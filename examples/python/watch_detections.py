#!/usr/bin/env python3
"""A robot controller in Python reading xtiond's detections with the official iceoryx2
binding (`pip install iceoryx2==0.10.0`, the version matching the daemon's crate).

The structures mirror docs/ipc.md byte for byte; the iceoryx2 type names must match the Rust
ones (`xtiond::Detections`, `xtiond::LabelTable`).

    python3 examples/python/watch_detections.py [--prefix xtiond] [--root DIR] [--count N] [--json]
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


class Object(ctypes.Structure):
    _fields_ = [
        ("track_id", ctypes.c_uint32),
        ("label_id", ctypes.c_int32),
        ("probability", ctypes.c_float),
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
        ("objects", Object * MAX_OBJECTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "xtiond::Detections"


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


def label_name(labels, label_id):
    if label_id == LABEL_UNCLASSIFIED:
        return "unclassified"
    if label_id == LABEL_UNKNOWN:
        return "unknown"
    return labels[label_id] if 0 <= label_id < len(labels) else f"label#{label_id}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", default="xtiond")
    ap.add_argument("--root", default=None, help="iceoryx2 root directory (the daemon's ipc.root)")
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--timeout", type=float, default=10.0)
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
            det_service = (
                node.service_builder(iox2.ServiceName.new(f"{args.prefix}/detections"))
                .publish_subscribe(Detections)
                .open()
            )
            break
        except Exception as e:  # the daemon may not be up yet
            if time.monotonic() > deadline:
                print(f"cannot open {args.prefix}/detections: {e!r} (is xtiond running as this user?)", file=sys.stderr)
                return 2
            time.sleep(0.05)
    subscriber = det_service.subscriber_builder().create()
    event = node.service_builder(iox2.ServiceName.new(f"{args.prefix}/detections")).event().open()
    listener = event.listener_builder().create()
    labels_service = (
        node.service_builder(iox2.ServiceName.new(f"{args.prefix}/labels"))
        .publish_subscribe(LabelTable)
        .open()
    )
    labels_sub = labels_service.subscriber_builder().create()
    labels = []

    def poll_labels(labels):
        while True:
            s = labels_sub.receive()
            if s is None:
                return labels
            labels = s.payload().contents.names_list()

    # The label table is published with history 1: it arrives once the daemon has seen us.
    label_deadline = time.monotonic() + 2.0
    while not labels and time.monotonic() < label_deadline:
        labels = poll_labels(labels)
        time.sleep(0.01)

    got = 0
    last = time.monotonic()
    while got < args.count:
        listener.timed_wait(iox2.Duration.from_millis(200))
        labels = poll_labels(labels)
        while got < args.count:
            sample = subscriber.receive()
            if sample is None:
                break
            d = sample.payload().contents
            objects = []
            for o in d.objects[: min(d.num_objects, MAX_OBJECTS)]:
                objects.append(
                    {
                        "track_id": o.track_id,
                        "label_id": o.label_id,
                        "label": label_name(labels, o.label_id),
                        "probability": o.probability,
                        "passes": o.passes,
                        "position": list(o.position),
                        "yaw": o.yaw,
                        "points": o.points,
                    }
                )
            rec = {"frame": d.frame_index, "sequence": d.sequence, "latency_us": d.latency_us, "objects": objects}
            if args.json:
                print(json.dumps(rec), flush=True)
            else:
                print(f"frame {d.frame_index}: {len(objects)} objects " + ", ".join(f"{o['label']}#{o['track_id']}" for o in objects), flush=True)
            got += 1
            last = time.monotonic()
        if time.monotonic() - last > args.timeout:
            print(f"no detections for {args.timeout} s", file=sys.stderr)
            return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
