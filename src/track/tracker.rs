//! [`Tracker`]: association + class filter over views + Kalman, one [`Tracker::update`] per frame.
//!
//! Per frame:
//! 1. every live track is predicted one frame (its Kalman variances grow);
//! 2. observations are associated to tracks by centroid distance within `track.gate`
//!    ([`super::associate`]);
//! 3. a matched track fuses the observation: Kalman update of position and yaw, one class
//!    filter pass if the observation has class probabilities (`passes` counts these; the
//!    observation's centroid and extents say which view it is, [`super::bayes`]), extents and
//!    point count replaced by the observation's;
//! 4. every unmatched observation starts a new track with a new id;
//! 5. a track unseen for `track.expire_frames` consecutive frames is dropped (with
//!    `expire_frames = 1` a track is dropped as soon as one frame misses it).
//!
//! [`Tracker::update`] returns exactly one [`TrackState`] per usable observation, in
//! observation order (`observation == Some(i)`): the tracks seen this frame. Tracks that are
//! alive but unseen this frame are not returned; [`Tracker::tracks`] lists all live tracks.
//!
//! Ids start at 1 and increase (0 is never used, so C clients can use it as "none"); they wrap
//! after 2³²−1 tracks, skipping 0 and ids still alive.

use super::associate::associate;
use super::bayes::{validate_probabilities, BayesFilter, BayesParams, ViewKey};
use super::kalman::{KalmanParams, PoseFilter};
use super::TrackError;
use crate::config::TrackConfig;

/// A default yaw symmetry table (see [`Tracker::set_yaw_symmetry`]) from class names, for
/// objects lying on a work surface, matched on the name (case-insensitive):
/// `nut` → 6 (a hex nut lying flat), `bearing` (but not `bearing_box`) → 0 (a ring lying
/// flat), `container`, `profile`, `axis`, `tube` → 2 (boxes and bars lying down look the same
/// after a half turn); anything else → 1 (no symmetry assumed). A heuristic for the RoboCup@Work
/// object names; a deployment with other objects should pass its own table.
pub fn default_yaw_symmetry<S: AsRef<str>>(names: &[S]) -> Vec<u32> {
    names
        .iter()
        .map(|n| {
            let n = n.as_ref().to_ascii_lowercase();
            if n.contains("nut") {
                6
            } else if n.contains("bearing") && !n.contains("box") {
                0
            } else if ["container", "profile", "axis", "tube"]
                .iter()
                .any(|k| n.contains(k))
            {
                2
            } else {
                1
            }
        })
        .collect()
}

/// One cluster of this frame, as the daemon gives it to the tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Centroid, m, camera frame.
    pub position: [f32; 3],
    /// Bounding-box extents, m.
    pub extents: [f32; 3],
    /// Number of points of the cluster.
    pub points: u32,
    /// Class probabilities, one per class, summing to 1; None = no classifier ran.
    pub probabilities: Option<Vec<f32>>,
    /// Yaw of the best-matching CPH training view, rad; None = unknown.
    pub yaw: Option<f32>,
}

/// A track as reported for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackState {
    /// Track id, ≥ 1, stable while the track lives.
    pub id: u32,
    /// Decided class: the fused posterior's best class if it reaches the threshold;
    /// None = unclassified.
    pub label: Option<usize>,
    /// Fused posterior of the best class (0 before the first classified pass).
    pub probability: f32,
    /// Passes fused (frames in which this track got class probabilities).
    pub passes: u32,
    /// Fused posterior of "none of the objects the model knows" (0 for a model without an
    /// unknown-object hypothesis, and before the first pass).
    pub p_unknown: f32,
    /// Distinct views the fused posterior rests on (see [`super::bayes`]).
    pub views: u32,
    /// Kalman-filtered centroid, m.
    pub position: [f32; 3],
    /// Kalman-filtered yaw in (-π, π], rad (0 if never measured or the class is rotationally
    /// symmetric).
    pub yaw: f32,
    /// Extents of the latest observation, m.
    pub extents: [f32; 3],
    /// Point count of the latest observation.
    pub points: u32,
    /// Index of this frame's observation of the track (None: unseen this frame).
    pub observation: Option<usize>,
    /// Consecutive frames this track has been unseen (0 when seen this frame).
    pub unseen: u32,
}

#[derive(Debug, Clone)]
struct Track {
    id: u32,
    bayes: BayesFilter,
    pose: PoseFilter,
    extents: [f32; 3],
    points: u32,
    unseen: u32,
    observation: Option<usize>,
}

/// An observation after checking: what the filters may use.
struct Clean<'a> {
    position: [f32; 3],
    extents: [f32; 3],
    points: u32,
    probabilities: Option<&'a [f32]>,
    yaw: Option<f32>,
}

/// Where an observation was seen from, for the class filter's views.
fn view_of(o: &Clean) -> ViewKey {
    ViewKey {
        centroid: o.position,
        extents: o.extents,
    }
}

/// Multi-object tracker; see the module docs.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackConfig,
    num_classes: usize,
    tracks: Vec<Track>,
    next_id: u32,
    frame: u64,
    /// Rotational symmetry order per class (missing = 1, no symmetry; 0 = continuous).
    symmetry: Vec<u32>,
    /// Index of the unknown-object hypothesis among the filter's (None: the model has none).
    unknown: Option<usize>,
}

impl Tracker {
    pub fn new(cfg: &TrackConfig, num_classes: usize) -> Self {
        Tracker {
            cfg: cfg.clone(),
            num_classes,
            tracks: Vec::new(),
            next_id: 1,
            frame: 0,
            symmetry: Vec::new(),
            unknown: None,
        }
    }

    /// The class filter's parameters (from the configuration).
    fn bayes_params(&self) -> BayesParams {
        BayesParams::from(&self.cfg)
    }

    /// Which hypothesis is "none of the objects the model knows" (the last one of a model with
    /// a novelty part; None without). Tracks then report its posterior as `p_unknown`.
    pub fn set_unknown_hypothesis(&mut self, index: Option<usize>) {
        self.unknown = index.filter(|&i| i < self.num_classes);
    }

    /// The unknown-object hypothesis's index, if any.
    pub fn unknown_hypothesis(&self) -> Option<usize> {
        self.unknown
    }

    /// New parameters, applied from the next frame to existing tracks too (their state is kept).
    pub fn set_config(&mut self, cfg: &TrackConfig) {
        self.cfg = cfg.clone();
        let (bp, kp) = (self.bayes_params(), KalmanParams::from(cfg));
        for t in &mut self.tracks {
            t.bayes.set_params(bp);
            t.pose.set_params(kp);
        }
        // A lower expire_frames applies at the next update.
    }

    pub fn config(&self) -> &TrackConfig {
        &self.cfg
    }

    /// A different classifier (number of hypotheses: its classes, plus one with an
    /// unknown-object hypothesis): every track's posterior restarts from the uniform prior;
    /// positions and ids are kept.
    pub fn set_num_classes(&mut self, num_classes: usize) {
        if num_classes == self.num_classes {
            return;
        }
        self.num_classes = num_classes;
        self.unknown = self.unknown.filter(|&i| i < num_classes);
        for t in &mut self.tracks {
            t.bayes.reset(num_classes);
        }
        self.symmetry.clear();
    }

    pub fn num_classes(&self) -> usize {
        self.num_classes
    }

    /// Rotational symmetry order of each class's shape about the vertical axis, for yaw: 1 = none
    /// (the default for classes not listed), 2 = symmetric under a half turn (boxes, profiles),
    /// m = symmetric under 2π/m, 0 = rotationally symmetric (yaw not filtered, reported 0).
    /// A track uses the entry of its decided label, 1 while unclassified.
    pub fn set_yaw_symmetry(&mut self, per_class: &[u32]) {
        self.symmetry = per_class.to_vec();
    }

    /// Drop every track (ids keep increasing).
    pub fn clear(&mut self) {
        self.tracks.clear();
    }

    /// Frames processed so far.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// All live tracks, seen this frame or not (ordered by id), with the last threshold given.
    pub fn tracks(&self, threshold: f32) -> Vec<TrackState> {
        let mut v: Vec<TrackState> = self
            .tracks
            .iter()
            .map(|t| self.state(t, threshold))
            .collect();
        v.sort_by_key(|s| s.id);
        v
    }

    /// One frame. Lenient: an observation with a non-finite position is skipped, and invalid
    /// class probabilities or yaw are ignored (each with a warning); see [`Tracker::try_update`]
    /// for the strict variant. Returns one state per usable observation, in observation order.
    pub fn update(&mut self, observations: &[Observation], threshold: f32) -> Vec<TrackState> {
        let _span = tracing::trace_span!("track", n = observations.len()).entered();
        let clean: Vec<Option<Clean>> = observations
            .iter()
            .enumerate()
            .map(|(i, o)| {
                if !o.position.iter().all(|v| v.is_finite()) {
                    tracing::warn!(
                        "tracker: observation {i}: position {:?} is not finite, skipped",
                        o.position
                    );
                    return None;
                }
                let probabilities = o.probabilities.as_deref().and_then(|p| {
                    match validate_probabilities(p, self.num_classes) {
                        Ok(()) => Some(p),
                        Err(e) => {
                            tracing::warn!("tracker: observation {i}: {e}; probabilities ignored");
                            None
                        }
                    }
                });
                let yaw = o.yaw.filter(|y| y.is_finite());
                if o.yaw.is_some() && yaw.is_none() {
                    tracing::warn!("tracker: observation {i}: yaw {:?} ignored", o.yaw);
                }
                let extents = if o.extents.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    o.extents
                } else {
                    tracing::warn!(
                        "tracker: observation {i}: extents {:?} replaced by 0",
                        o.extents
                    );
                    [0.0; 3]
                };
                Some(Clean {
                    position: o.position,
                    extents,
                    points: o.points,
                    probabilities,
                    yaw,
                })
            })
            .collect();
        self.step(&clean, threshold)
    }

    /// One frame, strict: any invalid observation (non-finite position, extents or yaw, a
    /// probability vector of the wrong length or with invalid entries) is an error naming it,
    /// and the tracker is left unchanged.
    pub fn try_update(
        &mut self,
        observations: &[Observation],
        threshold: f32,
    ) -> Result<Vec<TrackState>, TrackError> {
        let _span = tracing::trace_span!("track", n = observations.len()).entered();
        let clean = observations
            .iter()
            .enumerate()
            .map(|(i, o)| self.check(i, o).map(Some))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(self.step(&clean, threshold))
    }

    fn check<'a>(&self, index: usize, o: &'a Observation) -> Result<Clean<'a>, TrackError> {
        let bad = |reason: String| TrackError::InvalidObservation { index, reason };
        if !o.position.iter().all(|v| v.is_finite()) {
            return Err(bad(format!("position {:?} is not finite", o.position)));
        }
        if !o.extents.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(bad(format!(
                "extents {:?} must be finite and >= 0",
                o.extents
            )));
        }
        if let Some(y) = o.yaw {
            if !y.is_finite() {
                return Err(bad(format!("yaw {y} is not finite")));
            }
        }
        if let Some(p) = o.probabilities.as_deref() {
            validate_probabilities(p, self.num_classes).map_err(|e| bad(e.to_string()))?;
        }
        Ok(Clean {
            position: o.position,
            extents: o.extents,
            points: o.points,
            probabilities: o.probabilities.as_deref(),
            yaw: o.yaw,
        })
    }

    fn symmetry_of(&self, bayes: &BayesFilter, threshold: f32) -> u32 {
        bayes
            .decide(threshold)
            .and_then(|c| self.symmetry.get(c).copied())
            .unwrap_or(1)
    }

    fn step(&mut self, obs: &[Option<Clean>], threshold: f32) -> Vec<TrackState> {
        self.frame += 1;
        for t in &mut self.tracks {
            t.pose.predict();
            t.observation = None;
        }
        let track_pos: Vec<[f32; 3]> = self.tracks.iter().map(|t| t.pose.position()).collect();
        let obs_pos: Vec<[f32; 3]> = obs
            .iter()
            .map(|o| o.as_ref().map_or([f32::NAN; 3], |o| o.position))
            .collect();
        let a = associate(&track_pos, &obs_pos, self.cfg.gate);
        let (bp, kp) = (self.bayes_params(), KalmanParams::from(&self.cfg));

        for (ti, oi) in a.track_observation.iter().enumerate() {
            let Some(oi) = *oi else { continue };
            let o = obs[oi]
                .as_ref()
                .expect("only usable observations associate");
            let sym = {
                let t = &self.tracks[ti];
                self.symmetry_of(&t.bayes, threshold)
            };
            let t = &mut self.tracks[ti];
            t.pose.update_position(o.position);
            if let Some(p) = o.probabilities {
                // Checked above: cannot fail.
                let _ = t.bayes.update_view(p, Some(view_of(o)));
            }
            if let Some(y) = o.yaw {
                t.pose.update_yaw(y, sym);
            }
            t.extents = o.extents;
            t.points = o.points;
            t.unseen = 0;
            t.observation = Some(oi);
        }

        for (oi, o) in obs.iter().enumerate() {
            let Some(o) = o else { continue };
            if a.observation_track[oi].is_some() {
                continue;
            }
            let mut bayes = BayesFilter::new(self.num_classes, bp);
            if let Some(p) = o.probabilities {
                let _ = bayes.update_view(p, Some(view_of(o)));
            }
            let yaw = if self.symmetry_of(&bayes, threshold) == 0 {
                None
            } else {
                o.yaw
            };
            let id = self.allocate_id();
            self.tracks.push(Track {
                id,
                bayes,
                pose: PoseFilter::new(o.position, yaw, kp),
                extents: o.extents,
                points: o.points,
                unseen: 0,
                observation: Some(oi),
            });
        }

        let expire = self.cfg.expire_frames.max(1);
        for t in &mut self.tracks {
            if t.observation.is_none() {
                t.unseen = t.unseen.saturating_add(1);
            }
        }
        self.tracks.retain(|t| t.unseen < expire);

        let mut out: Vec<TrackState> = self
            .tracks
            .iter()
            .filter(|t| t.observation.is_some())
            .map(|t| self.state(t, threshold))
            .collect();
        out.sort_by_key(|s| s.observation);
        out
    }

    fn allocate_id(&mut self) -> u32 {
        loop {
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1).max(1);
            if !self.tracks.iter().any(|t| t.id == id) {
                return id;
            }
        }
    }

    fn state(&self, t: &Track, threshold: f32) -> TrackState {
        let label = t.bayes.decide(threshold);
        let probability = if t.bayes.passes() > 0 {
            t.bayes.best().map_or(0.0, |(_, p)| p)
        } else {
            0.0
        };
        let yaw = if self.symmetry_of(&t.bayes, threshold) == 0 {
            0.0
        } else {
            t.pose.yaw()
        };
        TrackState {
            id: t.id,
            label,
            probability,
            passes: t.bayes.passes(),
            p_unknown: match (self.unknown, t.bayes.passes()) {
                (Some(u), 1..) => t.bayes.posterior().get(u).copied().unwrap_or(0.0),
                _ => 0.0,
            },
            views: t.bayes.views() as u32,
            position: t.pose.position(),
            yaw,
            extents: t.extents,
            points: t.points,
            observation: t.observation,
            unseen: t.unseen,
        }
    }
}
