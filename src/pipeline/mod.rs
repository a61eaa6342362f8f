//! Tabletop segmentation, two methods (`segment.method`):
//!
//! - `organized` (default, [`organized`]): on the organized image, the support plane only
//!   ([`organized::support`]), then pixels joined unless a depth discontinuity or a concave
//!   crease separates them ([`organized::normals`], [`organized::regions`]): touching and stacked objects come apart;
//! - `euclidean`: the glovebox paper's pipeline, depth frame → 3-D points → voxel grid → crop
//!   box → plane removal → Euclidean clusters, its Table II values as defaults; one module per
//!   stage ([`points`], [`voxel`], [`crop`], [`plane`], [`cluster`]). The faithful baseline.
//!
//! [`quality`] scores either against mOSD ground truth. [`Segmenter`] runs the stages, each in
//! its own `tracing` span, and keeps every buffer between frames, so that a steady stream of
//! frames allocates only the output clusters. See `docs/segmentation.md`.

pub mod cluster;
pub mod columns;
pub mod crop;
pub mod organized;
pub mod plane;
pub mod points;
pub mod quality;
mod radix;
pub mod view;
pub mod voxel;

use crate::config::{Config, SegmentConfig, SegmentMethod};
use crate::geometry::pointcloud::PointCloud;
use std::time::Instant;
use xtiond_client::frame::RawFrame;

pub use organized::CueCounts;
pub use plane::Plane;
pub use view::{FrameView, ViewError, ViewTables};

/// Segmentation errors. Degenerate scenes (no points, no plane, everything cropped) are not
/// errors: they give an empty result.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error("invalid segmentation config: {0}")]
    Config(String),
    /// The frame's header or images do not fit together (see [`ViewError`]).
    #[error("bad input frame: {0}")]
    BadFrame(ViewError),
    /// A cloud of more points than a `u32` index can name.
    #[error("bad input frame: {points} points is too many")]
    TooManyPoints { points: usize },
    /// A cloud whose colours are neither one per point nor none.
    #[error("bad input frame: cloud has {points} points but {colors} colours")]
    ColourCount { points: usize, colors: usize },
    #[error("voxel grid too fine for the crop box: {0}")]
    GridTooFine(String),
}

/// Milliseconds spent in each stage of one frame (0 for the stages the method does not have:
/// `euclidean` runs points, voxel, crop, plane, cluster; `organized` runs points (the working
/// image and the crop box), plane, normals, edges, regions, cluster).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    pub points: f64,
    pub voxel: f64,
    pub crop: f64,
    pub plane: f64,
    pub normals: f64,
    pub edges: f64,
    pub regions: f64,
    pub cluster: f64,
    pub total: f64,
}

impl StageTimings {
    /// `(name, ms)` of every stage, in pipeline order, then the total.
    pub fn stages(&self) -> [(&'static str, f64); 9] {
        [
            ("points", self.points),
            ("voxel", self.voxel),
            ("crop", self.crop),
            ("plane", self.plane),
            ("normals", self.normals),
            ("edges", self.edges),
            ("regions", self.regions),
            ("cluster", self.cluster),
            ("total", self.total),
        ]
    }
}

/// Point counts after each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageCounts {
    /// Input points / pixels.
    pub input: u32,
    /// Valid points.
    pub points: u32,
    /// Voxels (only cells that intersect the crop box are formed); `organized`: working
    /// pixels (every `stride`-th pixel of every `stride`-th row).
    pub voxels: u32,
    /// Voxels inside the crop box; `organized`: valid working pixels inside it.
    pub cropped: u32,
    /// Voxels left after plane removal; `organized`: working pixels above the support plane.
    pub remaining: u32,
}

/// One object candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// 1, 2, ... in order of decreasing size.
    pub id: u32,
    /// `euclidean`: voxel-grid points (voxel centroids); `organized`: the cluster's working
    /// pixels (every `stride`-th pixel of every `stride`-th row); metres, camera frame.
    pub points: Vec<[f32; 3]>,
    /// Colour of each point (`euclidean`: the voxel's mean).
    pub colors: Vec<[u8; 3]>,
    /// Input pixels (valid points) whose voxel is in the cluster.
    pub pixels: u32,
    /// Indices of those input points, ascending: the pixel index (row-major) for organized
    /// inputs, the point index for unorganized clouds. Later stages build their own cloud of
    /// the cluster from them (e.g. the classifier's, at its training clouds' voxel leaf).
    pub indices: Vec<u32>,
    /// Mean of `points`.
    pub centroid: [f32; 3],
    /// Axis-aligned bounds of `points`.
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Cluster {
    /// A cluster with no points yet (id 0), room for `points` points and `pixels` indices.
    pub(crate) fn empty(points: usize, pixels: usize) -> Cluster {
        Cluster {
            id: 0,
            points: Vec::with_capacity(points),
            colors: Vec::with_capacity(points),
            pixels: 0,
            indices: Vec::with_capacity(pixels),
            centroid: [0.0; 3],
            min: [f32::INFINITY; 3],
            max: [f32::NEG_INFINITY; 3],
        }
    }
}

/// Mean of the points (summed in f64); the origin when there are none.
pub(crate) fn mean_point(pts: &[[f32; 3]]) -> [f32; 3] {
    let mut s = [0f64; 3];
    for p in pts {
        for a in 0..3 {
            s[a] += p[a] as f64;
        }
    }
    let n = pts.len().max(1) as f64;
    [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
}

/// `v` emptied and refilled with `n` copies of `x` (a per-pixel buffer for a new image size).
pub(crate) fn reset<T: Clone>(v: &mut Vec<T>, n: usize, x: T) {
    v.clear();
    v.resize(n, x);
}

/// The result for one frame.
#[derive(Debug, Clone, Default)]
pub struct Segmentation {
    /// The method that ran (`organized` falls back to `euclidean` for unorganized clouds).
    pub method: Option<SegmentMethod>,
    /// Clusters, largest first.
    pub clusters: Vec<Cluster>,
    /// Dominant support plane `ax + by + cz + d = 0` (unit normal towards the camera): the
    /// first plane removed.
    pub plane: Option<[f32; 4]>,
    /// Every removed plane in removal order.
    pub planes: Vec<Plane>,
    pub timings: StageTimings,
    pub counts: StageCounts,
    /// `(width, height, ids)`: cluster id per pixel (0 = none; ids above 65535 also 0), for
    /// organized inputs when [`Segmenter::set_label_image`] is on.
    pub label_image: Option<(u32, u32, Vec<u16>)>,
    /// What the organized method's segment-level cues did (all zero when none is on).
    pub cues: CueCounts,
}

/// The segmentation pipeline with its buffers.
#[derive(Debug)]
pub struct Segmenter {
    cfg: SegmentConfig,
    label_image: bool,
    pts: points::Points,
    grid: voxel::VoxelGrid,
    crop: crop::Cropped,
    planes: plane::PlaneRemoval,
    clus: cluster::Clustering,
    rem_pts: Vec<[f32; 3]>,
    voxel_cluster: Vec<u32>,
    /// The last frame went through the fused voxel pass: the grid's point voxels are indexed
    /// by input point, not by valid point.
    fused: bool,
    /// Valid input points of the last frame.
    n_valid: u32,
    org: organized::Organized,
    /// The last frame went through the organized method.
    last_organized: bool,
    /// The view tables of [`Segmenter::segment_frame`].
    tables: ViewTables,
}

/// What `run` voxelises.
#[derive(Clone, Copy)]
enum Input<'a> {
    View(&'a FrameView<'a>),
    Cloud(&'a PointCloud),
}

fn check(cfg: &SegmentConfig) -> Result<(), SegmentError> {
    let c = Config {
        segment: cfg.clone(),
        ..Default::default()
    };
    c.validate()
        .map_err(|e| SegmentError::Config(e.to_string()))
}

/// Seed of the RANSAC generator: fixed, so that a frame always segments the same way.
const RANSAC_SEED: u64 = 0x5EED_CAFE;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Segmenter {
    /// A segmenter with a validated configuration.
    pub fn new(cfg: &SegmentConfig) -> Result<Self, SegmentError> {
        check(cfg)?;
        Ok(Segmenter {
            cfg: cfg.clone(),
            label_image: false,
            pts: Default::default(),
            grid: Default::default(),
            crop: Default::default(),
            planes: Default::default(),
            clus: Default::default(),
            rem_pts: Vec::new(),
            voxel_cluster: Vec::new(),
            fused: false,
            n_valid: 0,
            org: Default::default(),
            last_organized: false,
            tables: ViewTables::default(),
        })
    }

    /// Replace the configuration (validated; on error the old one stays). Takes effect with
    /// the next frame.
    pub fn set_config(&mut self, cfg: &SegmentConfig) -> Result<(), SegmentError> {
        check(cfg)?;
        self.cfg = cfg.clone();
        Ok(())
    }

    pub fn config(&self) -> &SegmentConfig {
        &self.cfg
    }

    /// Produce [`Segmentation::label_image`] for organized inputs.
    pub fn set_label_image(&mut self, on: bool) {
        self.label_image = on;
    }

    /// Segment a depth (u16 mm, 0 = none) + RGB888 frame pair, intrinsics from its header
    /// (all-zero intrinsics: the nominal Kinect-class VGA values): its [`FrameView`], made
    /// here, through [`Segmenter::segment_view`].
    pub fn segment_frame(&mut self, frame: &RawFrame) -> Result<Segmentation, SegmentError> {
        let mut tables = std::mem::take(&mut self.tables);
        let out = match tables.view(frame) {
            Ok(view) => self.segment_view(&view),
            Err(e) => Err(SegmentError::BadFrame(e)),
        };
        self.tables = tables;
        out
    }

    /// Segment one frame's checked view (its points already back-projected).
    pub fn segment_view(&mut self, view: &FrameView<'_>) -> Result<Segmentation, SegmentError> {
        let t0 = Instant::now();
        let _span = tracing::debug_span!("segment", frame = view.frame().header.index).entered();
        {
            let _s = tracing::debug_span!("points").entered();
            self.pts.prepare_view(view);
        }
        if self.cfg.method == SegmentMethod::Organized {
            let src = organized::Source::Depth(organized::DepthPixels { view: *view });
            self.last_organized = true;
            let (org, cfg, n) = (&mut self.org, &self.cfg, self.pts.n_input);
            return Ok(organized_result(org, cfg, self.label_image, n, t0, src));
        }
        let t_points = ms(t0);
        self.run(t0, t_points, Input::View(view))
    }

    /// Segment a point cloud (metres, camera frame), organized or not; invalid points (any
    /// coordinate not finite) are skipped.
    pub fn segment_cloud(&mut self, cloud: &PointCloud) -> Result<Segmentation, SegmentError> {
        let t0 = Instant::now();
        let _span = tracing::debug_span!("segment").entered();
        {
            let _s = tracing::debug_span!("points").entered();
            self.pts.prepare_cloud(cloud)?;
        }
        if self.cfg.method == SegmentMethod::Organized {
            if cloud.is_organized() {
                let src = organized::Source::Cloud(organized::CloudPixels {
                    points: &cloud.points,
                    colors: &cloud.colors,
                    width: cloud.width as usize,
                    height: cloud.height as usize,
                });
                self.last_organized = true;
                let (org, cfg, n) = (&mut self.org, &self.cfg, self.pts.n_input);
                return Ok(organized_result(org, cfg, self.label_image, n, t0, src));
            }
            tracing::debug!("unorganized cloud: the organized method falls back to euclidean");
        }
        let t_points = ms(t0);
        self.run(t0, t_points, Input::Cloud(cloud))
    }

    /// `f(input point index, voxel)` for every input point of the last frame in a voxel.
    fn for_each_point_voxel(&self, mut f: impl FnMut(usize, u32)) {
        if self.fused {
            self.grid.for_each_point_voxel(f);
        } else {
            self.grid
                .for_each_point_voxel(|i, v| f(self.pts.src[i] as usize, v));
        }
    }

    /// Cluster id (0 = none) of each input point of the last frame.
    pub fn point_labels(&self) -> Vec<u32> {
        if self.last_organized {
            return self.org.full.clone();
        }
        let mut out = vec![0u32; self.pts.n_input];
        self.for_each_point_voxel(|i, v| out[i] = self.voxel_cluster[v as usize]);
        out
    }

    /// Voxelise the input: the fused pass when the grid suits it, else valid points first
    /// and then the hashed grid.
    fn voxelise(&mut self, input: Input<'_>) -> Result<(), SegmentError> {
        let cfg = &self.cfg;
        let src = match input {
            Input::View(v) => {
                let [x, y, z] = v.columns();
                voxel::Source::Image {
                    x,
                    y,
                    z,
                    color: v.color(),
                }
            }
            Input::Cloud(c) => voxel::Source::Cloud {
                points: &c.points,
                colors: &c.colors,
            },
        };
        if let Some(valid) = self
            .grid
            .run_fused(src, cfg.voxel_leaf, cfg.crop_min, cfg.crop_max)?
        {
            self.fused = true;
            self.n_valid = valid;
            return Ok(());
        }
        match input {
            Input::View(v) => self.pts.from_view(v),
            Input::Cloud(c) => self.pts.from_cloud(c)?,
        }
        self.fused = false;
        self.n_valid = self.pts.len() as u32;
        let image = self.pts.organized.map(|(w, _)| (&self.pts.src[..], w));
        self.grid.run_hashed(
            &self.pts.xyz,
            &self.pts.rgb,
            image,
            cfg.voxel_leaf,
            cfg.crop_min,
            cfg.crop_max,
        )
    }

    fn run(
        &mut self,
        t0: Instant,
        t_points: f64,
        input: Input<'_>,
    ) -> Result<Segmentation, SegmentError> {
        let mut tm = StageTimings {
            points: t_points,
            ..Default::default()
        };

        let t = Instant::now();
        {
            let _s = tracing::debug_span!("voxel").entered();
            self.voxelise(input)?;
        }
        tm.voxel = ms(t);
        let cfg = &self.cfg;

        let t = Instant::now();
        {
            let _s = tracing::debug_span!("crop").entered();
            self.crop
                .run(&self.grid.centroids, cfg.crop_min, cfg.crop_max);
        }
        tm.crop = ms(t);

        let t = Instant::now();
        {
            let _s = tracing::debug_span!("plane").entered();
            let p = plane::PlaneParams {
                mode: cfg.plane_mode,
                iterations: cfg.plane_iterations,
                distance: cfg.plane_distance,
                remaining_fraction: cfg.plane_remaining_fraction,
                seed: RANSAC_SEED,
            };
            self.planes.run(
                &self.crop.points.x,
                &self.crop.points.y,
                &self.crop.points.z,
                &p,
            );
        }
        tm.plane = ms(t);

        let t = Instant::now();
        {
            let _s = tracing::debug_span!("cluster").entered();
            self.rem_pts.clear();
            for &j in &self.planes.remaining {
                self.rem_pts.push(self.crop.points.get(j as usize));
            }
            self.clus.run(
                &self.rem_pts,
                cfg.cluster_tolerance,
                cfg.cluster_min_points,
                cfg.cluster_max_points,
                cfg.cluster_method,
            );
        }
        let mut clusters: Vec<Cluster> = self
            .clus
            .sizes
            .iter()
            .enumerate()
            .map(|(k, &s)| Cluster {
                id: k as u32 + 1,
                ..Cluster::empty(s as usize, 0)
            })
            .collect();
        self.voxel_cluster.clear();
        self.voxel_cluster.resize(self.grid.len(), 0);
        for (j, &l) in self.clus.label.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let v = self.crop.voxel[self.planes.remaining[j] as usize] as usize;
            self.voxel_cluster[v] = l;
            let c = &mut clusters[l as usize - 1];
            let p = self.grid.centroids[v];
            c.points.push(p);
            c.colors.push(self.grid.colors[v]);
            c.pixels += self.grid.counts[v];
            for (a, &x) in p.iter().enumerate() {
                c.min[a] = c.min[a].min(x);
                c.max[a] = c.max[a].max(x);
            }
        }
        for c in &mut clusters {
            c.centroid = mean_point(&c.points);
        }
        for c in &mut clusters {
            c.indices.reserve_exact(c.pixels as usize);
        }
        self.for_each_point_voxel(|i, v| {
            let id = self.voxel_cluster[v as usize];
            if id != 0 {
                clusters[id as usize - 1].indices.push(i as u32);
            }
        });
        tm.cluster = ms(t);

        let label_image = match self.pts.organized {
            Some((w, h)) if self.label_image => {
                let mut img = vec![0u16; w as usize * h as usize];
                self.for_each_point_voxel(|i, v| {
                    let id = self.voxel_cluster[v as usize];
                    if id <= u16::MAX as u32 {
                        img[i] = id as u16;
                    }
                });
                Some((w, h, img))
            }
            _ => None,
        };
        tm.total = ms(t0);
        self.last_organized = false;
        Ok(Segmentation {
            method: Some(SegmentMethod::Euclidean),
            clusters,
            plane: self.planes.planes.first().map(|p| p.coeffs),
            planes: self.planes.planes.clone(),
            timings: tm,
            counts: StageCounts {
                input: self.pts.n_input as u32,
                points: self.n_valid,
                voxels: self.grid.len() as u32,
                cropped: self.crop.len() as u32,
                remaining: self.planes.remaining.len() as u32,
            },
            label_image,
            cues: CueCounts::default(),
        })
    }
}

/// The organized method on one frame, as a [`Segmentation`].
fn organized_result(
    org: &mut organized::Organized,
    cfg: &SegmentConfig,
    want_label_image: bool,
    n_input: usize,
    t0: Instant,
    src: organized::Source<'_>,
) -> Segmentation {
    let o = org.run(src, cfg, RANSAC_SEED);
    let t = o.times;
    let (w, h) = src.size();
    let label_image = want_label_image.then(|| {
        let img = org
            .full
            .iter()
            .map(|&id| if id <= u16::MAX as u32 { id as u16 } else { 0 })
            .collect();
        (w as u32, h as u32, img)
    });
    let plane = o.support.map(|s| s.coeffs);
    Segmentation {
        method: Some(SegmentMethod::Organized),
        clusters: o.clusters,
        plane,
        planes: o
            .support
            .map(|s| Plane {
                coeffs: s.coeffs,
                inliers: s.inliers,
            })
            .into_iter()
            .collect(),
        timings: StageTimings {
            points: t.points,
            plane: t.plane,
            normals: t.normals,
            edges: t.edges,
            regions: t.regions,
            cluster: t.cluster,
            total: ms(t0),
            ..Default::default()
        },
        counts: StageCounts {
            input: n_input as u32,
            points: o.valid,
            voxels: o.working,
            cropped: o.cropped,
            remaining: o.candidates,
        },
        label_image,
        cues: o.cues,
    }
}
