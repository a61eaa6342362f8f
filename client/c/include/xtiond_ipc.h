/*
 * xtiond_ipc.h: the messages xtiond publishes over iceoryx2, for C and C++ robot controllers.
 *
 * Every struct here is byte for byte the Rust `#[repr(C)]` type named in its comment
 * (little-endian x86-64, no pointers). docs/ipc.md describes each field and each service;
 * tests/e2e/c_header.rs compiles this header with the system C and C++ compilers and checks
 * every size, alignment and offset asserted at the bottom against the Rust layout, and the
 * value of every field written from C and read back by Rust.
 *
 * A controller that links libxtiond_client (xtiond_client.h, which includes this header for
 * the message structs) needs nothing of iceoryx2: the rest of this comment concerns programs
 * that use iceoryx2's own C or C++ bindings instead. Those must be iceoryx2 0.10.0's, built
 * from iceoryx2's repository at the tag v0.10.0 (iceoryx2-ffi/c with cargo, then iceoryx2-c /
 * iceoryx2-cxx with CMake; not on crates.io): docs/ipc.md, "With iceoryx2's own bindings".
 *
 * iceoryx2 checks a payload's type NAME, size and alignment when a client opens a service: a
 * wrong name fails with a bare `IncompatibleTypes`. The names are the XTIOND_TYPE_NAME_*
 * strings below:
 *   - C (iceoryx2-ffi):  iox2_service_builder_pub_sub_set_payload_type_details(builder,
 *       iox2_type_variant_e_FIXED_SIZE, XTIOND_TYPE_NAME_DETECTIONS,
 *       strlen(XTIOND_TYPE_NAME_DETECTIONS), sizeof(xtiond_detections_t),
 *       XTIOND_ALIGNOF(xtiond_detections_t));  (the user header stays iceoryx2's default,
 *       "()"; XTIOND_ALIGNOF is C11's _Alignof, or C++'s alignof: plain alignof in C needs
 *       <stdalign.h>).
 *   - C++ (iceoryx2-cxx): each struct carries `static constexpr const char* IOX2_TYPE_NAME`
 *       when compiled as C++, which iceoryx2-cxx uses as the type name; use the struct as the
 *       payload type directly: `.publish_subscribe<xtiond_detections_t>()`.
 *
 * Services are named "<prefix>/<what>" (prefix = the daemon's ipc.prefix, "xtiond" by default):
 * XTIOND_SERVICE_* below. A daemon with a non-default ipc.root keeps its iceoryx2 files there:
 * set the same root path in the client's iceoryx2 config (C: iox2_config_global_set_root_path,
 * C++: config.global().set_root_path(...)), with a trailing '/'.
 */
#ifndef XTIOND_IPC_H
#define XTIOND_IPC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
#define XTIOND_TYPE_NAME(name) static constexpr const char* IOX2_TYPE_NAME = name;
#define XTIOND_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#define XTIOND_ALIGNOF(t) alignof(t)
extern "C" {
#else
#define XTIOND_TYPE_NAME(name)
#define XTIOND_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#define XTIOND_ALIGNOF(t) _Alignof(t)
#endif

/* ---- names ------------------------------------------------------------------------------ */

#define XTIOND_DEFAULT_PREFIX "xtiond"
#define XTIOND_SERVICE_FRAMES "frames"         /* pub/sub xtiond_raw_frame_t + event */
#define XTIOND_SERVICE_DETECTIONS "detections" /* pub/sub xtiond_detections_t + event */
#define XTIOND_SERVICE_LABELS "labels"         /* pub/sub xtiond_label_table_t, history 1 */
#define XTIOND_SERVICE_STATUS "status"         /* pub/sub xtiond_status_t, history 1 */
#define XTIOND_SERVICE_CONTROL "control"       /* request-response */

#define XTIOND_TYPE_NAME_RAW_FRAME "xtiond::RawFrame"
#define XTIOND_TYPE_NAME_DETECTIONS "xtiond::Detections.v2"
#define XTIOND_TYPE_NAME_LABEL_TABLE "xtiond::LabelTable"
#define XTIOND_TYPE_NAME_STATUS "xtiond::Status.v2"
#define XTIOND_TYPE_NAME_CONTROL_REQUEST "xtiond::ControlRequest"
#define XTIOND_TYPE_NAME_CONTROL_RESPONSE "xtiond::ControlResponse"
/* The user header of every service: iceoryx2's default, the Rust unit type. */
#define XTIOND_TYPE_NAME_USER_HEADER "()"

/* ---- detections ------------------------------------------------------------------------- */

#define XTIOND_MAX_OBJECTS 64
#define XTIOND_LABEL_UNCLASSIFIED (-1) /* classifier below classify.threshold */
#define XTIOND_LABEL_UNKNOWN (-2)      /* none of the objects the model knows, or no model */

/* The detections layout this header describes (xtiond_detections_t.layout, and the ".v2" of
 * its type name): a client built with another one cannot open the service (IncompatibleTypes),
 * and a reader of raw memory should check `layout` first. */
#define XTIOND_DETECTIONS_LAYOUT 2

/* xtiond_detections_t.frame: the frame of positions, boxes and yaws (output.frame). */
#define XTIOND_FRAME_CAMERA 0 /* optical: x right, y down, z forward */
#define XTIOND_FRAME_TABLE 1  /* z up from the support plane, origin below the camera */
#define XTIOND_FRAME_BASE 2   /* the robot's base (output.base_from_camera) */

/* One object, in the message's frame; metres, radians.
 * Rust: xtiond_client::transport::detections::Object */
typedef struct xtiond_object {
    uint32_t track_id;    /* stable while the object is tracked */
    int32_t label_id;     /* index into the label table, or XTIOND_LABEL_* */
    float probability;    /* fused probability of label_id */
    float p_unknown;      /* fused probability of none of the known classes (0: model without that hypothesis) */
    uint32_t passes;      /* frames in which this track was observed */
    float position[3];    /* Kalman-filtered centroid */
    float yaw;            /* camera: about the plane normal; table/base: about z (0 if no view matched) */
    float extents[3];     /* box extents along the principal axes */
    float box_min[3];     /* axis-aligned box in the message's frame */
    float box_max[3];
    uint32_t points;      /* cluster points after the voxel grid */
    uint32_t pixels;      /* image pixels in the cluster */
} xtiond_object_t;

/* One processed frame. Rust: xtiond_client::transport::detections::Detections ("xtiond::Detections.v2") */
typedef struct xtiond_detections {
    XTIOND_TYPE_NAME("xtiond::Detections.v2")
    uint32_t layout;              /* XTIOND_DETECTIONS_LAYOUT of the daemon */
    uint32_t frame;               /* XTIOND_FRAME_* of the numbers below */
    uint64_t frame_index;         /* the source's frame index (docs/ipc.md: against sequence) */
    uint64_t sequence;            /* the daemon's frame count since it started */
    uint64_t device_timestamp_us;
    uint64_t grab_time_ns;        /* wall clock, ns since the Unix epoch */
    uint64_t publish_time_ns;     /* wall clock, ns since the Unix epoch */
    uint32_t latency_us;          /* grab -> publish, monotonic clock */
    uint32_t num_objects;         /* valid entries in objects */
    uint32_t truncated;           /* objects found beyond XTIOND_MAX_OBJECTS */
    uint32_t labels_version;      /* the label table version the label ids refer to */
    float plane[4];               /* support plane a x + b y + c z + d = 0, camera frame (zeros: none) */
    float output_from_camera[12]; /* row-major [R | t]: p_frame = R p_camera + t (identity: camera) */
    uint32_t no_plane;            /* 1: the table frame was asked for, this frame has no plane;
                                     the numbers are then in the camera frame */
    uint32_t _pad;
    xtiond_object_t objects[XTIOND_MAX_OBJECTS];
} xtiond_detections_t;

/* ---- labels ------------------------------------------------------------------------------ */

#define XTIOND_MAX_LABELS 64
#define XTIOND_LABEL_LEN 48

/* 64 names of 48 bytes each, NUL-padded UTF-8 (a name of 48 bytes has no NUL: at most 47 are
 * written). names[label_id] is the name of label_id. Rust: xtiond_client::transport::labels::LabelTable */
typedef struct xtiond_label_table {
    XTIOND_TYPE_NAME("xtiond::LabelTable")
    uint32_t version; /* 1 at every start of the daemon, +1 per model loaded at run time */
    uint32_t count;   /* valid names */
    uint8_t names[XTIOND_MAX_LABELS][XTIOND_LABEL_LEN];
} xtiond_label_table_t;

/* ---- status ------------------------------------------------------------------------------ */

enum xtiond_device_state {
    XTIOND_DEVICE_STARTING = 0,
    XTIOND_DEVICE_STREAMING = 1,
    XTIOND_DEVICE_STALLED = 2,
    XTIOND_DEVICE_DISCONNECTED = 3,
    XTIOND_DEVICE_ENDED = 4
};

/* Health, about 5 times a second. Rust: xtiond_client::transport::status::Status ("xtiond::Status.v2") */
typedef struct xtiond_status {
    XTIOND_TYPE_NAME("xtiond::Status.v2")
    uint32_t pid;
    uint32_t device_state;          /* enum xtiond_device_state */
    uint64_t uptime_ms;
    uint64_t frames_in;             /* grabbed and published on <p>/frames */
    uint64_t frames_processed;
    uint64_t frames_dropped_pipeline;
    uint64_t frames_failed;
    uint64_t frames_dropped_device;
    uint64_t stalls;
    uint64_t reconnects;
    float fps_in;                   /* last second */
    float fps_out;
    uint32_t latency_p50_us;        /* grab -> publish, last second */
    uint32_t latency_p99_us;
    uint32_t copies_per_frame;
    uint32_t no_plane;              /* 1: output.frame = "table" and the last frame had no plane */
    uint64_t config_version;        /* parameter changes applied */
    uint8_t device[96];             /* device name and URI, NUL-padded */
    uint8_t last_error[160];        /* NUL-padded */
    uint64_t frames_corrupt;        /* corrupt frames the camera skipped */
    uint64_t frames_produced;       /* = frames_in + frames_dropped_device + frames_corrupt */
    uint32_t reconnect_delay_ms;    /* while the camera is away: wait before the next attempt */
    uint32_t open_world;            /* XTIOND_OPEN_WORLD_*: can the model say "unknown"? */
    uint8_t model_sha256[32];       /* SHA-256 of the classify.model file in force (zeros: none) */
    uint8_t pose_model_sha256[32];  /* of the classify.pose_model file in force (zeros: none) */
    uint32_t pipeline_stuck;        /* 1: the camera delivers but the pipeline processes nothing */
    uint32_t _pad;
} xtiond_status_t;

/* xtiond_status_t.open_world (daemons before the field wrote 0) */
#define XTIOND_OPEN_WORLD_NO_MODEL 0u  /* no classifier: nothing is named */
#define XTIOND_OPEN_WORLD_CLOSED 1u    /* no unknown-object hypothesis: objects it was not taught may be named */
#define XTIOND_OPEN_WORLD_OPEN 2u      /* objects unlike the training data are published as unknown */

/* ---- control (request-response) ---------------------------------------------------------- */

#define XTIOND_CONTROL_OP_GET 0u
#define XTIOND_CONTROL_OP_SET 1u
#define XTIOND_CONTROL_TEXT_LEN 2048
#define XTIOND_CONTROL_REPLY_LEN 8192

/* GET: text = a dotted key, or empty for the whole configuration (TOML).
 * SET: text = key=value lines, applied together or not at all.
 * Rust: xtiond_client::transport::control::Request ("xtiond::ControlRequest") */
typedef struct xtiond_control_request {
    XTIOND_TYPE_NAME("xtiond::ControlRequest")
    uint32_t op;
    uint8_t text[XTIOND_CONTROL_TEXT_LEN]; /* NUL-terminated UTF-8 */
} xtiond_control_request_t;

/* Rust: xtiond_client::transport::control::Response ("xtiond::ControlResponse") */
typedef struct xtiond_control_response {
    XTIOND_TYPE_NAME("xtiond::ControlResponse")
    uint32_t ok;       /* 1 done, 0 refused (text says why) */
    uint64_t version;  /* configuration version after the request */
    uint8_t text[XTIOND_CONTROL_REPLY_LEN];
} xtiond_control_response_t;

/* ---- raw frames -------------------------------------------------------------------------- */

#define XTIOND_MAX_WIDTH 640
#define XTIOND_MAX_HEIGHT 480
#define XTIOND_MAX_PIXELS (XTIOND_MAX_WIDTH * XTIOND_MAX_HEIGHT)
#define XTIOND_FRAME_REGISTERED 1u /* depth registered to colour */
#define XTIOND_FRAME_HAS_COLOR 2u  /* the colour image is valid */
/* The daemon's frames service aligns payloads to 64 bytes; opening it with the struct's own
 * alignment (8) is accepted. */
#define XTIOND_FRAME_PAYLOAD_ALIGNMENT 64

/* Rust: xtiond_client::frame::Intrinsics */
typedef struct xtiond_intrinsics {
    float fx, fy, cx, cy;
} xtiond_intrinsics_t;

/* Rust: xtiond_client::frame::FrameHeader */
typedef struct xtiond_frame_header {
    uint64_t index;               /* source frame index */
    uint64_t sequence;            /* daemon's publish count */
    uint64_t device_timestamp_us;
    uint64_t grab_time_ns;        /* wall clock */
    uint64_t grab_mono_ns;        /* CLOCK_MONOTONIC */
    uint32_t depth_width;
    uint32_t depth_height;
    uint32_t color_width;
    uint32_t color_height;
    xtiond_intrinsics_t intrinsics;
    uint32_t flags;               /* XTIOND_FRAME_* */
    uint32_t copies;              /* pixel copies between driver and this sample */
} xtiond_frame_header_t;

/* One registered depth + colour pair, 1.5 MB: read it in place from the sample, never copy it
 * onto the stack. Rust: xtiond_client::frame::RawFrame ("xtiond::RawFrame") */
typedef struct xtiond_raw_frame {
    XTIOND_TYPE_NAME("xtiond::RawFrame")
    xtiond_frame_header_t header;
    uint16_t depth[XTIOND_MAX_PIXELS];    /* mm, row-major, depth_width x depth_height valid */
    uint8_t color[XTIOND_MAX_PIXELS * 3]; /* RGB888, row-major, color_width x color_height valid */
} xtiond_raw_frame_t;

/* ---- layout checks (tests/e2e/c_header.rs compares every number with the Rust types) ------ */

#define XTIOND_ASSERT_SIZE(T, n) XTIOND_STATIC_ASSERT(sizeof(T) == (n), #T " size")
#define XTIOND_ASSERT_ALIGN(T, n) XTIOND_STATIC_ASSERT(XTIOND_ALIGNOF(T) == (n), #T " alignment")
#define XTIOND_ASSERT_OFFSET(T, f, n) \
    XTIOND_STATIC_ASSERT(offsetof(T, f) == (n), #T "." #f " offset")

XTIOND_ASSERT_SIZE(xtiond_object_t, 80);
XTIOND_ASSERT_ALIGN(xtiond_object_t, 4);
XTIOND_ASSERT_OFFSET(xtiond_object_t, track_id, 0);
XTIOND_ASSERT_OFFSET(xtiond_object_t, label_id, 4);
XTIOND_ASSERT_OFFSET(xtiond_object_t, probability, 8);
XTIOND_ASSERT_OFFSET(xtiond_object_t, p_unknown, 12);
XTIOND_ASSERT_OFFSET(xtiond_object_t, passes, 16);
XTIOND_ASSERT_OFFSET(xtiond_object_t, position, 20);
XTIOND_ASSERT_OFFSET(xtiond_object_t, yaw, 32);
XTIOND_ASSERT_OFFSET(xtiond_object_t, extents, 36);
XTIOND_ASSERT_OFFSET(xtiond_object_t, box_min, 48);
XTIOND_ASSERT_OFFSET(xtiond_object_t, box_max, 60);
XTIOND_ASSERT_OFFSET(xtiond_object_t, points, 72);
XTIOND_ASSERT_OFFSET(xtiond_object_t, pixels, 76);

XTIOND_ASSERT_SIZE(xtiond_detections_t, 5256);
XTIOND_ASSERT_ALIGN(xtiond_detections_t, 8);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, layout, 0);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, frame, 4);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, frame_index, 8);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, sequence, 16);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, device_timestamp_us, 24);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, grab_time_ns, 32);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, publish_time_ns, 40);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, latency_us, 48);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, num_objects, 52);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, truncated, 56);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, labels_version, 60);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, plane, 64);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, output_from_camera, 80);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, no_plane, 128);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, _pad, 132);
XTIOND_ASSERT_OFFSET(xtiond_detections_t, objects, 136);

XTIOND_ASSERT_SIZE(xtiond_label_table_t, 3080);
XTIOND_ASSERT_ALIGN(xtiond_label_table_t, 4);
XTIOND_ASSERT_OFFSET(xtiond_label_table_t, version, 0);
XTIOND_ASSERT_OFFSET(xtiond_label_table_t, count, 4);
XTIOND_ASSERT_OFFSET(xtiond_label_table_t, names, 8);

XTIOND_ASSERT_SIZE(xtiond_status_t, 456);
XTIOND_ASSERT_ALIGN(xtiond_status_t, 8);
XTIOND_ASSERT_OFFSET(xtiond_status_t, pid, 0);
XTIOND_ASSERT_OFFSET(xtiond_status_t, device_state, 4);
XTIOND_ASSERT_OFFSET(xtiond_status_t, uptime_ms, 8);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_in, 16);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_processed, 24);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_dropped_pipeline, 32);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_failed, 40);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_dropped_device, 48);
XTIOND_ASSERT_OFFSET(xtiond_status_t, stalls, 56);
XTIOND_ASSERT_OFFSET(xtiond_status_t, reconnects, 64);
XTIOND_ASSERT_OFFSET(xtiond_status_t, fps_in, 72);
XTIOND_ASSERT_OFFSET(xtiond_status_t, fps_out, 76);
XTIOND_ASSERT_OFFSET(xtiond_status_t, latency_p50_us, 80);
XTIOND_ASSERT_OFFSET(xtiond_status_t, latency_p99_us, 84);
XTIOND_ASSERT_OFFSET(xtiond_status_t, copies_per_frame, 88);
XTIOND_ASSERT_OFFSET(xtiond_status_t, no_plane, 92);
XTIOND_ASSERT_OFFSET(xtiond_status_t, config_version, 96);
XTIOND_ASSERT_OFFSET(xtiond_status_t, device, 104);
XTIOND_ASSERT_OFFSET(xtiond_status_t, last_error, 200);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_corrupt, 360);
XTIOND_ASSERT_OFFSET(xtiond_status_t, frames_produced, 368);
XTIOND_ASSERT_OFFSET(xtiond_status_t, reconnect_delay_ms, 376);
XTIOND_ASSERT_OFFSET(xtiond_status_t, open_world, 380);
XTIOND_ASSERT_OFFSET(xtiond_status_t, model_sha256, 384);
XTIOND_ASSERT_OFFSET(xtiond_status_t, pose_model_sha256, 416);
XTIOND_ASSERT_OFFSET(xtiond_status_t, pipeline_stuck, 448);
XTIOND_ASSERT_OFFSET(xtiond_status_t, _pad, 452);

XTIOND_ASSERT_SIZE(xtiond_control_request_t, 2052);
XTIOND_ASSERT_ALIGN(xtiond_control_request_t, 4);
XTIOND_ASSERT_OFFSET(xtiond_control_request_t, op, 0);
XTIOND_ASSERT_OFFSET(xtiond_control_request_t, text, 4);

XTIOND_ASSERT_SIZE(xtiond_control_response_t, 8208);
XTIOND_ASSERT_ALIGN(xtiond_control_response_t, 8);
XTIOND_ASSERT_OFFSET(xtiond_control_response_t, ok, 0);
XTIOND_ASSERT_OFFSET(xtiond_control_response_t, version, 8);
XTIOND_ASSERT_OFFSET(xtiond_control_response_t, text, 16);

XTIOND_ASSERT_SIZE(xtiond_intrinsics_t, 16);
XTIOND_ASSERT_ALIGN(xtiond_intrinsics_t, 4);
XTIOND_ASSERT_OFFSET(xtiond_intrinsics_t, fx, 0);
XTIOND_ASSERT_OFFSET(xtiond_intrinsics_t, fy, 4);
XTIOND_ASSERT_OFFSET(xtiond_intrinsics_t, cx, 8);
XTIOND_ASSERT_OFFSET(xtiond_intrinsics_t, cy, 12);

XTIOND_ASSERT_SIZE(xtiond_frame_header_t, 80);
XTIOND_ASSERT_ALIGN(xtiond_frame_header_t, 8);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, index, 0);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, sequence, 8);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, device_timestamp_us, 16);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, grab_time_ns, 24);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, grab_mono_ns, 32);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, depth_width, 40);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, depth_height, 44);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, color_width, 48);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, color_height, 52);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, intrinsics, 56);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, flags, 72);
XTIOND_ASSERT_OFFSET(xtiond_frame_header_t, copies, 76);

XTIOND_ASSERT_SIZE(xtiond_raw_frame_t, 1536080);
XTIOND_ASSERT_ALIGN(xtiond_raw_frame_t, 8);
XTIOND_ASSERT_OFFSET(xtiond_raw_frame_t, header, 0);
XTIOND_ASSERT_OFFSET(xtiond_raw_frame_t, depth, 80);
XTIOND_ASSERT_OFFSET(xtiond_raw_frame_t, color, 614480);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* XTIOND_IPC_H */
