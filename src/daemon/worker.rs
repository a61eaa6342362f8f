//! The pipeline thread: receive each frame in place from shared memory, segment, classify,
//! track, publish detections. Frame accounting: a gap in the frames' sequence numbers is a
//! frame this thread never saw (it was overwritten in its queue) and is counted as dropped.

use super::models::Models;
use super::shared::{count_excess, Shared};
use super::DaemonError;
use crate::classify::Classifier;
use crate::config::Config;
use crate::draw::Scene;
use crate::pipeline::{FrameView, Segmentation, Segmenter, ViewTables};
use crate::track::{Observation, TrackState, Tracker};
use std::sync::atomic::Ordering;
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::Duration;
use xtiond_client::frame::RawFrame;
use xtiond_client::transport::detections::{
    Detections, DetectionsPublisher, Object, LABEL_UNCLASSIFIED, LABEL_UNKNOWN, MAX_OBJECTS,
};
use xtiond_client::transport::frames::FrameSubscriber;
use xtiond_client::transport::labels::{LabelTable, LabelsPublisher};

/// Everything the pipeline thread computes per frame; usable without the transport (tests,
/// benchmarks, `xtiond segment`).
pub struct Stages {
    pub segmenter: Segmenter,
    pub classifier: Option<Arc<Classifier>>,
    pub tracker: Tracker,
    pub threshold: f32,
    model_path: Option<std::path::PathBuf>,
    /// CPH model run only for yaw when `classifier` gives none (`classify.pose_model`).
    pub pose: Option<Arc<Classifier>>,
    pose_path: Option<std::path::PathBuf>,
    pub labels_version: u32,
    /// The frame detections are published in (`[output]`).
    pub output: super::output::OutputTransform,
    /// The last frame's class probabilities per observation (for the page's details).
    probabilities: Vec<Option<Vec<f32>>>,
    /// The frame's view (checked, back-projected), made once a frame by `process`.
    tables: ViewTables,
    /// The last frame's transform into the output frame (resolved once a frame by `process`).
    frame_pose: Option<super::output::FramePose>,
}

impl Stages {
    /// The stages `cfg` describes, its models loaded from their files on this thread.
    pub fn new(cfg: &Config) -> Result<Stages, DaemonError> {
        Self::with_models(cfg, &Models::load_now(&cfg.classify)?)
    }

    /// The stages `cfg` describes with models already loaded (`models` must be what
    /// `cfg.classify` names): nothing is read from disk.
    pub fn with_models(cfg: &Config, models: &Models) -> Result<Stages, DaemonError> {
        let segmenter = Segmenter::new(&cfg.segment)?;
        let classifier = models.classifier();
        let n = classifier.as_ref().map_or(0, |c| c.num_hypotheses());
        let mut tracker = Tracker::new(&cfg.track, n);
        if let Some(c) = &classifier {
            tracker.set_yaw_symmetry(&crate::track::default_yaw_symmetry(c.classes()));
            open_world(&mut tracker, c, cfg.classify.model.as_deref());
        }
        Ok(Stages {
            segmenter,
            tracker,
            classifier,
            threshold: cfg.classify.threshold,
            model_path: cfg.classify.model.clone(),
            pose: models.pose(),
            pose_path: cfg.classify.pose_model.clone(),
            labels_version: 1,
            output: super::output::OutputTransform::new(cfg)?,
            probabilities: Vec::new(),
            tables: ViewTables::default(),
            frame_pose: None,
        })
    }

    /// Apply a changed configuration from the next frame on, with the models it names already
    /// loaded (`models`). Returns true if the label table changed (another model).
    pub fn reconfigure(&mut self, cfg: &Config, models: &Models) -> Result<bool, DaemonError> {
        self.segmenter.set_config(&cfg.segment)?;
        self.output = super::output::OutputTransform::new(cfg)?;
        self.tracker.set_config(&cfg.track);
        self.threshold = cfg.classify.threshold;
        // Another model is another loaded file, whatever its path (a file changed on disk
        // and named again is loaded anew at the same path).
        let same = |a: &Option<Arc<Classifier>>, b: &Option<Arc<Classifier>>| match (a, b) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if !same(&models.pose(), &self.pose) {
            self.pose = models.pose();
            self.pose_path = cfg.classify.pose_model.clone();
        }
        if !same(&models.classifier(), &self.classifier) {
            let classifier = models.classifier();
            let n = classifier.as_ref().map_or(0, |c| c.num_hypotheses());
            // Keep track ids and positions; only the class posteriors start again.
            self.tracker.set_num_classes(n);
            match &classifier {
                Some(c) => {
                    open_world(&mut self.tracker, c, cfg.classify.model.as_deref());
                    describe_open_world(c, cfg.classify.model.as_deref());
                }
                None => self.tracker.set_unknown_hypothesis(None),
            }
            self.tracker.set_yaw_symmetry(
                &classifier
                    .as_ref()
                    .map(|c| crate::track::default_yaw_symmetry(c.classes()))
                    .unwrap_or_default(),
            );
            self.classifier = classifier;
            self.model_path = cfg.classify.model.clone();
            self.labels_version += 1;
            return Ok(true);
        }
        Ok(false)
    }

    /// The decision threshold applied: `classify.threshold`, raised to the model's calibrated
    /// threshold (its out-of-fold FPR target) when the model has one, so a configuration can
    /// make the rule stricter but not looser than what the model was validated for.
    pub fn effective_threshold(&self) -> f32 {
        match self.classifier.as_ref().and_then(|c| c.threshold()) {
            Some(t) => self.threshold.max(t),
            None => self.threshold,
        }
    }

    pub fn label_names(&self) -> Vec<String> {
        self.classifier
            .as_ref()
            .map(|c| c.classes().to_vec())
            .unwrap_or_default()
    }

    /// Segment, classify and track one frame: its view is made (checked, back-projected)
    /// here, once, and every stage reads it.
    pub fn process(
        &mut self,
        frame: &RawFrame,
    ) -> Result<(Segmentation, Vec<TrackState>), DaemonError> {
        self.frame_pose = None;
        let view = {
            let _s = tracing::debug_span!("view", frame = frame.header.index).entered();
            self.tables
                .view(frame)
                .map_err(|e| DaemonError::Segment(crate::pipeline::SegmentError::BadFrame(e)))?
        };
        let seg = self.segmenter.segment_view(&view)?;
        let up = seg.plane.map(|p| [p[0], p[1], p[2]]);
        let observations: Vec<Observation> = {
            let _s = tracing::debug_span!("classify", clusters = seg.clusters.len()).entered();
            seg.clusters
                .iter()
                .map(|c| {
                    let mut clouds = ClusterClouds::default();
                    // Each model sees the cluster the way its training clouds were made.
                    let pred = self
                        .classifier
                        .as_ref()
                        .map(|m| clouds.predict(m, &view, c, up));
                    let yaw = pred.as_ref().and_then(|p| p.yaw).or_else(|| {
                        self.pose
                            .as_ref()
                            .and_then(|m| clouds.predict(m, &view, c, up).yaw)
                    });
                    Observation {
                        position: c.centroid,
                        extents: principal_extents(&c.points),
                        points: c.points.len() as u32,
                        yaw,
                        // A pass whose features were not finite carries no evidence.
                        probabilities: pred.filter(|p| p.finite).map(|p| p.hypotheses()),
                    }
                })
                .collect()
        };
        self.probabilities = observations
            .iter()
            .map(|o| o.probabilities.clone())
            .collect();
        // The tracker opens its own "track" span.
        let tracks = self
            .tracker
            .update(&observations, self.effective_threshold());
        self.frame_pose = {
            let _s = tracing::debug_span!("output").entered();
            Some(self.output.resolve(seg.plane))
        };
        Ok((seg, tracks))
    }

    /// The view of the frame last given to [`Stages::process`] (made there; `None` for
    /// another frame).
    pub fn view<'a>(&'a self, frame: &'a RawFrame) -> Option<FrameView<'a>> {
        self.tables.last(frame)
    }

    /// The last processed frame's transform into the output frame.
    fn frame_pose(&self, seg: &Segmentation) -> super::output::FramePose {
        // (`process` resolved it; a caller's own segmentation gets its own)
        match self.frame_pose {
            Some(p) => p,
            None => self.output.resolve(seg.plane),
        }
    }

    /// Whether the last processed frame has no support plane where the output frame needs
    /// one.
    pub fn no_plane(&self) -> bool {
        self.frame_pose.is_some_and(|p| p.no_plane)
    }

    /// Fill a detections message from one frame's results.
    pub fn fill(
        &self,
        frame: &RawFrame,
        seg: &Segmentation,
        tracks: &[TrackState],
        d: &mut Detections,
    ) {
        let h = &frame.header;
        d.frame_index = h.index;
        d.sequence = h.sequence;
        d.device_timestamp_us = h.device_timestamp_us;
        d.grab_time_ns = h.grab_time_ns;
        d.labels_version = self.labels_version;
        d.latency_us =
            (xtiond_client::frame::mono_now_ns().saturating_sub(h.grab_mono_ns) / 1000) as u32;
        d.plane = seg.plane.unwrap_or([0.0; 4]);
        let out = self.frame_pose(seg);
        d.frame = out.frame;
        d.output_from_camera = out.pose.to_rows();
        d.no_plane = out.no_plane as u32;
        let seen: Vec<&TrackState> = tracks.iter().filter(|t| t.observation.is_some()).collect();
        d.num_objects = seen.len().min(MAX_OBJECTS) as u32;
        d.truncated = seen.len().saturating_sub(MAX_OBJECTS) as u32;
        for (o, t) in d.objects.iter_mut().zip(seen) {
            let c = &seg.clusters[t.observation.unwrap_or(0)];
            let (box_min, box_max) = out.bounds(&c.points, (c.min, c.max));
            *o = Object {
                track_id: t.id,
                label_id: match (&self.classifier, t.label) {
                    (None, _) => LABEL_UNKNOWN,
                    (Some(_), None) => LABEL_UNCLASSIFIED,
                    // The hypothesis after the classes: none of the objects the model knows.
                    (Some(c), Some(l)) if l >= c.classes().len() => LABEL_UNKNOWN,
                    (Some(_), Some(l)) => l as i32,
                },
                probability: if self.classifier.is_some() {
                    t.probability
                } else {
                    0.0
                },
                // The filter's "none of the objects the model knows" (0 for a model without
                // that hypothesis).
                p_unknown: if self.classifier.is_some() {
                    t.p_unknown
                } else {
                    0.0
                },
                passes: t.passes,
                position: out.position(t.position),
                yaw: out.yaw(t.yaw, || crate::features::cph::fallback_up(&c.points)),
                extents: t.extents,
                box_min,
                box_max,
                points: c.points.len() as u32,
                pixels: c.pixels,
            };
        }
    }
}

/// The model's open-world behaviour for the tracker (which hypothesis is "unknown").
fn open_world(tracker: &mut Tracker, c: &Classifier, _path: Option<&std::path::Path>) {
    tracker.set_unknown_hypothesis(c.has_novelty().then_some(c.classes().len()));
}

/// The model's open-world behaviour in the log (whether it has an unknown hypothesis): once
/// when the pipeline starts with it or takes it up, not for every trial of a change.
fn describe_open_world(c: &Classifier, path: Option<&std::path::Path>) {
    let name = path.map(|p| p.display().to_string()).unwrap_or_default();
    for line in c.describe_open_world() {
        if c.has_novelty() {
            tracing::info!("model {name}: {line}");
        } else {
            tracing::warn!("model {name}: {line}");
        }
    }
}

impl Stages {
    /// Per cluster of the last frame (segmentation order), its `n` most probable hypotheses
    /// this frame (empty without a model or for a pass without evidence).
    pub fn cluster_top_classes(&self, n: usize) -> Vec<Vec<(String, f32)>> {
        let names = self.label_names();
        self.probabilities
            .iter()
            .map(|p| match p {
                Some(p) => crate::classify::top_classes(&names, p, n),
                None => Vec::new(),
            })
            .collect()
    }

    /// Per seen track (the detections' order), this frame's three most probable classes.
    pub fn top_classes(&self, tracks: &[TrackState]) -> Vec<Vec<(String, f32)>> {
        let names = self.label_names();
        tracks
            .iter()
            .filter_map(|t| t.observation)
            .take(MAX_OBJECTS)
            .map(|i| match self.probabilities.get(i) {
                Some(Some(p)) => crate::classify::top_classes(&names, p, 3),
                _ => Vec::new(),
            })
            .collect()
    }
}

/// A cluster's classification clouds (one per voxel leaf), built from the view's points of
/// the cluster's pixels when a model first needs one and reused by the next model with the
/// same leaf (the classifier's by the pose model).
#[derive(Default)]
struct ClusterClouds {
    clouds: Vec<(u32, crate::PointCloud)>,
}

impl ClusterClouds {
    /// Classifies a cluster on its classification cloud: rebuilt from the cluster's own pixels
    /// at the voxel leaf of the model's training clouds, on a lattice aligned with the table
    /// normal (`classify::cloud`); models without a recorded leaf get the segmentation's voxel
    /// points.
    fn predict(
        &mut self,
        m: &Classifier,
        view: &FrameView<'_>,
        c: &crate::pipeline::Cluster,
        up: Option<[f32; 3]>,
    ) -> crate::classify::Prediction {
        if let Some(leaf) = m.leaf() {
            let key = leaf.to_bits();
            if let Some((_, cloud)) = self.clouds.iter().find(|(k, _)| *k == key) {
                return m.predict(&cloud.points, &cloud.colors, up);
            }
            match crate::classify::cloud::from_view(view, &c.indices, leaf, up) {
                Ok(cloud) => {
                    let p = m.predict(&cloud.points, &cloud.colors, up);
                    self.clouds.push((key, cloud));
                    return p;
                }
                Err(e) => tracing::warn!(cluster = c.id, "classification cloud: {e}"),
            }
        }
        m.predict(&c.points, &c.colors, up)
    }
}

/// Box extents along the cluster's principal axes (length ≥ width ≥ height by variance).
fn principal_extents(points: &[[f32; 3]]) -> [f32; 3] {
    if points.len() < 3 {
        return [0.0; 3];
    }
    let pca = crate::features::pca::Pca::fit(points);
    let (lo, hi) = crate::features::pca::bounds(&pca.transform(points));
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

/// How long a stopping pipeline thread waits for the grab thread to finish its last frame.
const STOP_DRAIN: Duration = Duration::from_secs(5);

pub fn run(shared: Arc<Shared>, ready: Sender<Result<(), DaemonError>>) -> Result<(), DaemonError> {
    let result = run_inner(&shared, &ready);
    shared.worker_done.store(true, Ordering::SeqCst);
    if let Err(e) = &result {
        tracing::error!("pipeline thread stopped: {e}");
        shared.set_error(&e.to_string());
        shared.stop.store(true, Ordering::SeqCst);
    }
    result
}

fn run_inner(shared: &Shared, ready: &Sender<Result<(), DaemonError>>) -> Result<(), DaemonError> {
    let _span = tracing::info_span!("pipeline").entered();
    let (mut cfg, models) = shared.config_and_models();
    let setup = (|| {
        let frames = FrameSubscriber::open_or_create(&cfg.ipc, "xtiond-pipeline")?;
        let node = xtiond_client::transport::node(&cfg.ipc, "xtiond-results")?;
        let detections = DetectionsPublisher::create(&node, &cfg.ipc)?;
        let labels = LabelsPublisher::create(&node, &cfg.ipc)?;
        let stages = Stages::with_models(&cfg, &models)?;
        if let Some(c) = &stages.classifier {
            describe_open_world(c, cfg.classify.model.as_deref());
        }
        labels.publish(&LabelTable::new(
            stages.labels_version,
            &stages.label_names(),
        ))?;
        // Before the camera's first frame: see `warmup`.
        match super::warmup::warm_up(&cfg, &models) {
            Some((t, n)) => tracing::info!(
                ms = t.as_millis() as u64,
                objects = n,
                "pipeline warmed up on a synthetic cluttered frame"
            ),
            None => tracing::debug!("pipeline not warmed up (no synthetic frame)"),
        }
        Ok::<_, DaemonError>((frames, node, detections, labels, stages))
    })();
    let (frames, _node, detections, labels, mut stages) = match setup {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Err(DaemonError::SetupFailed { thread: "pipeline" });
        }
    };
    let mut version = shared.config_version.load(Ordering::SeqCst);
    let mut expected_seq: Option<u64> = None;
    let mut stop_seen: Option<std::time::Instant> = None;
    loop {
        shared
            .worker_heartbeat
            .store(xtiond_client::frame::mono_now_ns(), Ordering::Relaxed);
        labels.update_connections();
        let v = shared.config_version.load(Ordering::SeqCst);
        if v != version {
            version = v;
            let (c, models) = shared.config_and_models();
            cfg = c;
            match stages.reconfigure(&cfg, &models) {
                Ok(true) => labels.publish(&LabelTable::new(
                    stages.labels_version,
                    &stages.label_names(),
                ))?,
                Ok(false) => {}
                Err(e) => {
                    tracing::error!("new configuration could not be applied: {e}");
                    shared.set_error(&e.to_string());
                }
            }
        }
        let sample = frames.receive_timeout(Duration::from_millis(50))?;
        let Some(sample) = sample else {
            // On a stop, the grab thread may still publish the frame it is grabbing: keep
            // receiving until it has finished (or failed to within STOP_DRAIN), so that frame
            // is processed or counted like every other.
            let give_up = shared.stopping() && {
                let t = *stop_seen.get_or_insert_with(std::time::Instant::now);
                t.elapsed() > STOP_DRAIN
            };
            if shared.grab_done.load(Ordering::SeqCst) || give_up {
                // Input ended: whatever was published and is not in our queue was dropped.
                let published = shared.counters.frames_in.load(Ordering::SeqCst);
                let seen = expected_seq.unwrap_or(0);
                count_excess(&shared.counters.frames_dropped_pipeline, published, seen);
                break;
            }
            continue;
        };
        let frame: &RawFrame = sample.payload();
        let seq = frame.header.sequence;
        // A gap in the sequence numbers: frames overwritten in the queue before we got them.
        count_excess(
            &shared.counters.frames_dropped_pipeline,
            seq,
            expected_seq.unwrap_or(0),
        );
        expected_seq = Some(seq + 1);
        shared.copies.store(frame.header.copies, Ordering::Relaxed);
        match stages.process(frame) {
            Ok((seg, tracks)) => {
                let _s = tracing::debug_span!("publish").entered();
                // Subscribers that connected meanwhile get the label table (history) now,
                // before these detections reach them.
                labels.update_connections();
                let mut d = Detections::default();
                stages.fill(frame, &seg, &tracks, &mut d);
                detections.publish(|dst| *dst = d)?;
                shared.no_plane.store(stages.no_plane(), Ordering::Relaxed);
                let now = xtiond_client::frame::mono_now_ns();
                let lat = (now.saturating_sub(frame.header.grab_mono_ns) / 1000) as u32;
                shared.record_latency(now, lat);
                shared
                    .counters
                    .frames_processed
                    .fetch_add(1, Ordering::SeqCst);
                shared.last_frame.offer(frame);
                if let Some(view) = stages.view(frame) {
                    // the page gets what was published
                    shared.ui.offer(|| {
                        let mut s = Scene::new(&view, &seg.clusters, &d, &stages.label_names());
                        s.top_classes = stages.top_classes(&tracks);
                        s
                    });
                }
            }
            Err(e) => {
                tracing::warn!(frame = frame.header.index, "frame not processed: {e}");
                shared.set_error(&format!("frame {}: {e}", frame.header.index));
                shared.counters.frames_failed.fetch_add(1, Ordering::SeqCst);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::view::BACK_PROJECTED;

    fn back_projected() -> u64 {
        BACK_PROJECTED.with(|c| c.get())
    }

    /// A frame's pixels are back-projected once, by its view: segmentation, classification
    /// (a model without yaw and the pose model beside it), filling and drawing read it.
    #[test]
    fn each_pixel_is_back_projected_once_a_frame() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        let mut cfg = Config::default();
        cfg.classify.model = Some(dir.join("svm.model.json"));
        cfg.classify.pose_model = Some(dir.join("cph.model.json"));
        let mut stages = Stages::new(&cfg).unwrap();
        assert!(stages.classifier.is_some() && stages.pose.is_some());
        let mut rec =
            crate::formats::recording::RecordingReader::open(dir.join("table.xrec")).unwrap();
        let mut f = RawFrame::boxed_zeroed();
        for k in 0..3 {
            rec.read_frame_into(&mut f).unwrap().unwrap();
            f.header.sequence = k;
            let before = back_projected();
            let (seg, tracks) = stages.process(&f).unwrap();
            assert!(seg.clusters.len() >= 3, "{} clusters", seg.clusters.len());
            let mut d = Detections::default();
            stages.fill(&f, &seg, &tracks, &mut d);
            assert!(d.num_objects >= 3);
            assert!(
                d.objects().iter().any(|o| o.yaw != 0.0),
                "the pose model ran"
            );
            let view = stages.view(&f).unwrap();
            let scene = Scene::new(&view, &seg.clusters, &d, &stages.label_names());
            assert_eq!(scene.draw().object_boxes.len(), d.num_objects as usize);
            let pixels = (f.header.depth_width * f.header.depth_height) as u64;
            assert_eq!(back_projected() - before, pixels, "frame {k}");
        }
        // the view is of the frame processed last only
        f.header.sequence += 1;
        assert!(stages.view(&f).is_none());
    }
}
