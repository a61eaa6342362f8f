//! What rviz2 draws of one frame: `visualization_msgs/msg/MarkerArray` with a box (namespace
//! `boxes`) and a text label (`labels`) per object, the marker id being the track id; the
//! markers of tracks that are gone are deleted, in the same array.
//!
//! Each marker lives [`LIFETIME`] in rviz2 unless the next frame replaces it, so a bridge
//! that dies leaves nothing standing; the very first array starts with a DELETEALL (markers
//! an earlier bridge left are cleared).

use crate::detections::{bbox, header, up};
use crate::msgs::builtin_interfaces::Duration;
use crate::msgs::geometry_msgs::{Point, Pose, Quaternion, Vector3};
use crate::msgs::std_msgs::{ColorRGBA, Header};
use crate::msgs::visualization_msgs::{
    Marker, MarkerArray, ADD, CUBE, DELETE, DELETEALL, TEXT_VIEW_FACING,
};
use std::collections::BTreeSet;
use xtiond::config::FrameIds;
use xtiond_client::transport::detections::{Detections, Object, LABEL_UNCLASSIFIED, LABEL_UNKNOWN};

/// The markers' namespaces.
pub const BOXES: &str = "boxes";
pub const LABELS: &str = "labels";

/// How long rviz2 shows a marker that no later array replaces.
pub const LIFETIME: std::time::Duration = std::time::Duration::from_secs(1);

/// The label's height (m) and its gap above the box.
const TEXT_HEIGHT: f64 = 0.025;
const TEXT_GAP: f64 = 0.02;

/// Distinct colours for the classes (by label id), light enough to read on rviz2's grey.
const PALETTE: [[f32; 3]; 8] = [
    [0.12, 0.47, 0.71],
    [1.00, 0.50, 0.05],
    [0.17, 0.63, 0.17],
    [0.58, 0.40, 0.74],
    [0.55, 0.34, 0.29],
    [0.89, 0.47, 0.76],
    [0.74, 0.74, 0.13],
    [0.09, 0.75, 0.81],
];

/// A track id as a marker id (`int32`).
pub fn marker_id(track_id: u32) -> i32 {
    (track_id & 0x7fff_ffff) as i32
}

/// The box colour of a label: its class colour; unknown objects red, unclassified grey.
pub fn colour(label_id: i32) -> ColorRGBA {
    let [r, g, b] = match label_id {
        LABEL_UNKNOWN => [0.90, 0.10, 0.10],
        LABEL_UNCLASSIFIED => [0.60, 0.60, 0.60],
        id => PALETTE[id.rem_euclid(PALETTE.len() as i32) as usize],
    };
    ColorRGBA { r, g, b, a: 0.5 }
}

/// The label's text: name, fused probability, track id.
pub fn text(o: &Object, name: &str) -> String {
    format!("{name} {:.2} #{}", o.probability, o.track_id)
}

/// The markers of one bridge: which ids are shown, so that vanished ones are deleted.
#[derive(Debug, Default)]
pub struct Markers {
    shown: BTreeSet<i32>,
    started: bool,
}

impl Markers {
    pub fn new() -> Markers {
        Markers::default()
    }

    /// The ids currently shown.
    pub fn shown(&self) -> &BTreeSet<i32> {
        &self.shown
    }

    /// The array for one frame: a box and a label per object, then a DELETE of both markers
    /// of every track shown before and not in this frame.
    pub fn frame(
        &mut self,
        d: &Detections,
        frames: &FrameIds,
        label_name: &dyn Fn(i32) -> String,
    ) -> MarkerArray {
        let h = header(d, frames);
        let mut markers = self.start(&h);
        let mut now = BTreeSet::new();
        for o in d.objects() {
            let id = marker_id(o.track_id);
            now.insert(id);
            let b = bbox(o);
            let scale = Vector3 {
                x: b.size.x.max(1e-3),
                y: b.size.y.max(1e-3),
                z: b.size.z.max(1e-3),
            };
            markers.push(marker(
                &h,
                BOXES,
                id,
                CUBE,
                b.center,
                scale,
                colour(o.label_id),
            ));
            // Above the box, along the frame's up: half the box's extent that way, and a gap.
            let u = up(d, o).map(|v| v as f64);
            let half =
                0.5 * (u[0].abs() * b.size.x + u[1].abs() * b.size.y + u[2].abs() * b.size.z);
            let lift = half + TEXT_GAP + TEXT_HEIGHT / 2.0;
            let c = b.center.position;
            let at = Pose {
                position: Point {
                    x: c.x + u[0] * lift,
                    y: c.y + u[1] * lift,
                    z: c.z + u[2] * lift,
                },
                orientation: Quaternion::IDENTITY,
            };
            let white = ColorRGBA {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            };
            let mut label = marker(
                &h,
                LABELS,
                id,
                TEXT_VIEW_FACING,
                at,
                Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: TEXT_HEIGHT,
                },
                white,
            );
            label.text = text(o, &label_name(o.label_id));
            markers.push(label);
        }
        let gone: Vec<i32> = self.shown.difference(&now).copied().collect();
        markers.extend(deletions(&h, &gone));
        self.shown = now;
        MarkerArray { markers }
    }

    /// Delete every marker shown (the daemon is gone: nothing should stand for objects nobody
    /// sees any more). None when nothing is shown.
    pub fn clear(&mut self, frame_id: &str) -> Option<MarkerArray> {
        if self.shown.is_empty() {
            return None;
        }
        let h = Header {
            stamp: crate::msgs::builtin_interfaces::Time::now(),
            frame_id: frame_id.to_string(),
        };
        let mut markers = self.start(&h);
        let gone: Vec<i32> = std::mem::take(&mut self.shown).into_iter().collect();
        markers.extend(deletions(&h, &gone));
        Some(MarkerArray { markers })
    }

    /// The first array begins with a DELETEALL.
    fn start(&mut self, h: &Header) -> Vec<Marker> {
        if std::mem::replace(&mut self.started, true) {
            return Vec::new();
        }
        vec![Marker {
            header: h.clone(),
            action: DELETEALL,
            ..Default::default()
        }]
    }
}

fn marker(
    h: &Header,
    ns: &str,
    id: i32,
    type_: i32,
    pose: Pose,
    scale: Vector3,
    color: ColorRGBA,
) -> Marker {
    Marker {
        header: h.clone(),
        ns: ns.into(),
        id,
        type_,
        action: ADD,
        pose,
        scale,
        color,
        lifetime: Duration::from(LIFETIME),
        ..Default::default()
    }
}

/// DELETE markers for both namespaces of each id.
fn deletions<'a>(h: &'a Header, ids: &'a [i32]) -> impl Iterator<Item = Marker> + 'a {
    ids.iter().flat_map(move |&id| {
        [BOXES, LABELS].map(|ns| Marker {
            header: h.clone(),
            ns: ns.into(),
            id,
            action: DELETE,
            ..Default::default()
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_of(tracks: &[u32]) -> Detections {
        let mut d = Detections {
            num_objects: tracks.len() as u32,
            ..Default::default()
        };
        for (i, t) in tracks.iter().enumerate() {
            d.objects[i] = Object {
                track_id: *t,
                label_id: -1,
                box_min: [0.0, 0.0, 0.0],
                box_max: [0.1, 0.2, 0.3],
                ..Default::default()
            };
        }
        d
    }

    fn actions(a: &MarkerArray) -> Vec<(String, i32, i32)> {
        a.markers
            .iter()
            .map(|m| (m.ns.clone(), m.id, m.action))
            .collect()
    }

    #[test]
    fn vanished_tracks_are_deleted_once_and_the_first_array_clears_all() {
        let f = FrameIds::default();
        let name = |_| "unclassified".to_string();
        let mut m = Markers::new();
        let a = m.frame(&frame_of(&[3, 5]), &f, &name);
        assert_eq!(a.markers[0].action, DELETEALL);
        assert_eq!(a.markers.len(), 1 + 4);
        assert_eq!(a.markers[1].type_, CUBE);
        assert_eq!(a.markers[2].text, "unclassified 0.00 #3");
        let a = m.frame(&frame_of(&[5, 7]), &f, &name);
        let want_deleted = [
            (BOXES.to_string(), 3, DELETE),
            (LABELS.to_string(), 3, DELETE),
        ];
        assert_eq!(actions(&a)[4..], want_deleted[..]);
        let a = m.frame(&frame_of(&[5, 7]), &f, &name);
        assert!(
            a.markers.iter().all(|m| m.action == ADD),
            "{:?}",
            actions(&a)
        );
        let a = m.clear("base_link").unwrap();
        assert_eq!(a.markers.len(), 4);
        assert!(a.markers.iter().all(|m| m.action == DELETE));
        assert!(m.clear("base_link").is_none());
    }

    #[test]
    fn the_label_floats_above_the_box() {
        let f = FrameIds::default();
        let mut d = frame_of(&[1]);
        d.frame = xtiond_client::transport::detections::FRAME_TABLE;
        let a = Markers::new().frame(&d, &f, &|_| "x".into());
        let text = &a.markers[2];
        assert_eq!(text.type_, TEXT_VIEW_FACING);
        let z = text.pose.position.z;
        assert!(
            (z - (0.3 + TEXT_GAP + TEXT_HEIGHT / 2.0)).abs() < 1e-6,
            "{z}"
        );
        assert!(a.markers[1].scale.z > 0.29);
    }
}
