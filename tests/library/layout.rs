//! The message layouts documented in docs/ipc.md, checked field by field.

use std::mem::{align_of, offset_of, size_of};
use xtiond_client::frame::{FrameHeader, RawFrame};
use xtiond_client::transport::control::{Request, Response};
use xtiond_client::transport::detections::{Detections, Object};
use xtiond_client::transport::labels::LabelTable;
use xtiond_client::transport::status::Status;

#[test]
fn detections_layout_matches_the_docs() {
    assert_eq!((size_of::<Object>(), align_of::<Object>()), (80, 4));
    let o = [
        offset_of!(Object, track_id),
        offset_of!(Object, label_id),
        offset_of!(Object, probability),
        offset_of!(Object, p_unknown),
        offset_of!(Object, passes),
        offset_of!(Object, position),
        offset_of!(Object, yaw),
        offset_of!(Object, extents),
        offset_of!(Object, box_min),
        offset_of!(Object, box_max),
        offset_of!(Object, points),
        offset_of!(Object, pixels),
    ];
    assert_eq!(o, [0, 4, 8, 12, 16, 20, 32, 36, 48, 60, 72, 76]);
    assert_eq!(
        (size_of::<Detections>(), align_of::<Detections>()),
        (5256, 8)
    );
    let d = [
        offset_of!(Detections, layout),
        offset_of!(Detections, frame),
        offset_of!(Detections, frame_index),
        offset_of!(Detections, sequence),
        offset_of!(Detections, device_timestamp_us),
        offset_of!(Detections, grab_time_ns),
        offset_of!(Detections, publish_time_ns),
        offset_of!(Detections, latency_us),
        offset_of!(Detections, num_objects),
        offset_of!(Detections, truncated),
        offset_of!(Detections, labels_version),
        offset_of!(Detections, plane),
        offset_of!(Detections, output_from_camera),
        offset_of!(Detections, no_plane),
        offset_of!(Detections, objects),
    ];
    assert_eq!(
        d,
        [0, 4, 8, 16, 24, 32, 40, 48, 52, 56, 60, 64, 80, 128, 136]
    );
}

#[test]
fn status_labels_control_layouts_match_the_docs() {
    assert_eq!(size_of::<LabelTable>(), 3080);
    assert_eq!(offset_of!(LabelTable, names), 8);
    assert_eq!((size_of::<Status>(), align_of::<Status>()), (456, 8));
    assert_eq!(offset_of!(Status, uptime_ms), 8);
    assert_eq!(offset_of!(Status, fps_in), 72);
    assert_eq!(offset_of!(Status, copies_per_frame), 88);
    assert_eq!(offset_of!(Status, no_plane), 92);
    assert_eq!(offset_of!(Status, config_version), 96);
    assert_eq!(offset_of!(Status, device), 104);
    assert_eq!(offset_of!(Status, last_error), 200);
    assert_eq!(offset_of!(Status, frames_corrupt), 360);
    assert_eq!(offset_of!(Status, frames_produced), 368);
    assert_eq!(offset_of!(Status, reconnect_delay_ms), 376);
    assert_eq!(offset_of!(Status, model_sha256), 384);
    assert_eq!(offset_of!(Status, pose_model_sha256), 416);
    assert_eq!(offset_of!(Status, pipeline_stuck), 448);
    assert_eq!(size_of::<Request>(), 2052);
    assert_eq!(
        (
            size_of::<Response>(),
            offset_of!(Response, version),
            offset_of!(Response, text)
        ),
        (8208, 8, 16)
    );
}

#[test]
fn raw_frame_layout_matches_the_docs() {
    assert_eq!(size_of::<FrameHeader>(), 80);
    assert_eq!(offset_of!(FrameHeader, grab_mono_ns), 32);
    assert_eq!(offset_of!(FrameHeader, intrinsics), 56);
    assert_eq!(offset_of!(FrameHeader, copies), 76);
    assert_eq!(
        (size_of::<RawFrame>(), align_of::<RawFrame>()),
        (1_536_080, 8)
    );
    assert_eq!(offset_of!(RawFrame, depth), 80);
    assert_eq!(offset_of!(RawFrame, color), 614_480);
}
