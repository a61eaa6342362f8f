#!/usr/bin/env python3
"""An independent ROS 2 reader: Eclipse Cyclone DDS (PyPI `cyclonedds`), no ROS installation.

The message types below are written from the ROS 2 `.msg` definitions (common_interfaces,
vision_msgs 4.x), with the DDS type names rosidl gives them (`pkg::msg::dds_::Type_`), and read
as ROS 2 writes them (XCDR1). Every sample received is printed as one JSON line:
{"topic": NAME, "recv_ns": wall clock when the reader woke, "msg": {...every field...}}.

Cyclone is kept on this machine: interface `lo`, no multicast, peer 127.0.0.1.

    reader.py --domain 7 --topic detections=rt/xtiond/detections --topic status=rt/xtiond/status
"""
import argparse
import dataclasses
import json
import os
import sys
import time

LOOPBACK = """<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any">
<General><Interfaces><NetworkInterface name="lo"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex>
<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>
<Peers><Peer Address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""
os.environ["CYCLONEDDS_URI"] = LOOPBACK

from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState, WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


# builtin_interfaces
@dataclasses.dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32
    nanosec: uint32


@dataclasses.dataclass
class Duration(IdlStruct, typename=ros("builtin_interfaces", "Duration")):
    sec: int32
    nanosec: uint32


# std_msgs
@dataclasses.dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


@dataclasses.dataclass
class ColorRGBA(IdlStruct, typename=ros("std_msgs", "ColorRGBA")):
    r: float32
    g: float32
    b: float32
    a: float32


# geometry_msgs
@dataclasses.dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64
    y: float64
    z: float64


@dataclasses.dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64
    y: float64
    z: float64


@dataclasses.dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclasses.dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclasses.dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: array[float64, 36]


@dataclasses.dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclasses.dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


# vision_msgs
@dataclasses.dataclass
class ObjectHypothesis(IdlStruct, typename=ros("vision_msgs", "ObjectHypothesis")):
    class_id: str
    score: float64


@dataclasses.dataclass
class ObjectHypothesisWithPose(IdlStruct, typename=ros("vision_msgs", "ObjectHypothesisWithPose")):
    hypothesis: ObjectHypothesis
    pose: PoseWithCovariance


@dataclasses.dataclass
class BoundingBox3D(IdlStruct, typename=ros("vision_msgs", "BoundingBox3D")):
    center: Pose
    size: Vector3


@dataclasses.dataclass
class Detection3D(IdlStruct, typename=ros("vision_msgs", "Detection3D")):
    header: Header
    results: sequence[ObjectHypothesisWithPose]
    bbox: BoundingBox3D
    id: str


@dataclasses.dataclass
class Detection3DArray(IdlStruct, typename=ros("vision_msgs", "Detection3DArray")):
    header: Header
    detections: sequence[Detection3D]


# visualization_msgs (and the sensor_msgs type a Marker holds)
@dataclasses.dataclass
class CompressedImage(IdlStruct, typename=ros("sensor_msgs", "CompressedImage")):
    header: Header
    format: str
    data: sequence[uint8]


@dataclasses.dataclass
class UVCoordinate(IdlStruct, typename=ros("visualization_msgs", "UVCoordinate")):
    u: float32
    v: float32


@dataclasses.dataclass
class MeshFile(IdlStruct, typename=ros("visualization_msgs", "MeshFile")):
    filename: str
    data: sequence[uint8]


@dataclasses.dataclass
class Marker(IdlStruct, typename=ros("visualization_msgs", "Marker")):
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclasses.dataclass
class MarkerArray(IdlStruct, typename=ros("visualization_msgs", "MarkerArray")):
    markers: sequence[Marker]


# tf2_msgs
@dataclasses.dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: sequence[TransformStamped]


# diagnostic_msgs
@dataclasses.dataclass
class KeyValue(IdlStruct, typename=ros("diagnostic_msgs", "KeyValue")):
    key: str
    value: str


@dataclasses.dataclass
class DiagnosticStatus(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticStatus")):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclasses.dataclass
class DiagnosticArray(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticArray")):
    header: Header
    status: sequence[DiagnosticStatus]


# What each topic carries, and whether its reader asks for the samples published before it
# (transient local: /tf_static and the markers are written so).
KINDS = {
    "detections": (Detection3DArray, False),
    "markers": (MarkerArray, True),
    "status": (DiagnosticArray, False),
    "tf_static": (TFMessage, True),
    "tf": (TFMessage, False),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--topic", action="append", required=True,
                    help="KIND=DDS_TOPIC, KIND one of " + ", ".join(KINDS))
    ap.add_argument("--seconds", type=float, default=120.0, help="stop after this long")
    ap.add_argument("--summary", action="store_true",
                    help="print only stamp and receive time of each sample, and the status "
                         "entries' values (the benchmark)")
    a = ap.parse_args()
    dp = DomainParticipant(a.domain)
    readers = []
    for spec in a.topic:
        kind, name = spec.split("=", 1)
        typ, latched = KINDS[kind]
        qos = Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.History.KeepLast(1000),
            Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile,
            # ROS 2 writes XCDR1: a reader asking for XCDR2 only would get nothing.
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )
        reader = DataReader(dp, Topic(dp, name, typ), qos=qos)
        readers.append((kind, reader))
    ws = WaitSet(dp)
    for _, r in readers:
        ws.attach(ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any))
    out = sys.stdout
    print(json.dumps({"ready": True}), file=out, flush=True)
    deadline = time.monotonic() + a.seconds
    while time.monotonic() < deadline:
        ws.wait(duration(milliseconds=100))
        recv_ns = time.time_ns()
        for kind, r in readers:
            for s in r.take(N=1000):
                if a.summary and kind == "status":
                    line = {"topic": kind, "recv_ns": recv_ns,
                            "values": {e.name: {kv.key: kv.value for kv in e.values} for e in s.status}}
                elif a.summary:
                    h = s.header.stamp
                    line = {"topic": kind, "recv_ns": recv_ns, "stamp_ns": h.sec * 10**9 + h.nanosec}
                else:
                    line = {"topic": kind, "recv_ns": recv_ns, "msg": dataclasses.asdict(s)}
                out.write(json.dumps(line) + "\n")
        out.flush()


if __name__ == "__main__":
    try:
        main()
    except (BrokenPipeError, KeyboardInterrupt):
        pass
