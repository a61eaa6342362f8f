//! Labelled object clouds in the `DIR/<Label>/*.pcd` layout (the layout of
//! `../shared/datasets/atwork/`): one class per sub-folder, one segmented object per file.

use crate::features::cph;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Dataset failures.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot read dataset folder {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("dataset folder {0} has no class sub-folder with .pcd files")]
    Empty(PathBuf),
    #[error("cannot parse {path}: {msg}")]
    Pcd { path: PathBuf, msg: String },
    #[error("training sources: {0}")]
    Sources(String),
}

/// One labelled cloud.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Index into [`Dataset::classes`].
    pub label: usize,
    pub path: PathBuf,
    pub points: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    /// Vertical axis in the cloud's frame ([`cph::fallback_up`]: the atwork profiles' training
    /// clouds are in the camera frame, everything else in a robot frame with +z up; camera-frame
    /// clouds then share the table normal fitted by [`shared_camera_up`]).
    pub up: [f32; 3],
    /// Index into [`Dataset::sources`]: the folder the cloud was read from.
    pub source: usize,
}

/// What a source folder of a training set is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceRole {
    /// Trained on (a part library recorded anywhere, or clouds captured in the cell).
    Data,
    /// Recorded in the cell where the daemon runs: trained on like the others, and the
    /// decision threshold and the unknown-object calibration are fitted on its placements.
    Site,
}

/// One folder a dataset was read from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Source {
    /// The folder as given.
    pub path: String,
    pub role: SourceRole,
    /// SHA-256 over its files (class, file name, bytes), as [`Dataset::hash`] of it alone.
    pub hash: String,
    /// Its clouds per class.
    pub per_class: std::collections::BTreeMap<String, usize>,
}

/// A labelled dataset.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    /// Class names (the sub-folder names), sorted.
    pub classes: Vec<String>,
    pub samples: Vec<Sample>,
    /// SHA-256 over every (class, file name, file bytes), in sorted order; for a dataset of
    /// several sources, over each source's role and hash in order.
    pub hash: String,
    /// The folders the clouds were read from (one for [`Dataset::load`]).
    pub sources: Vec<Source>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Numeric file stems sort numerically ("2" before "10"), others lexically after them.
fn file_key(p: &Path) -> (u64, String) {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    (stem.parse::<u64>().unwrap_or(u64::MAX), stem)
}

impl Dataset {
    /// Loads every `DIR/<Label>/*.pcd` (invalid points dropped).
    pub fn load(dir: &Path) -> Result<Dataset, DatasetError> {
        Self::load_filtered(dir, |_, _| true)
    }

    /// Like [`Dataset::load`], keeping only files for which `keep(class, index_in_class)` holds
    /// (classes and hash still cover the kept files only).
    pub fn load_filtered(
        dir: &Path,
        mut keep: impl FnMut(&str, usize) -> bool,
    ) -> Result<Dataset, DatasetError> {
        let mut classes: Vec<(String, Vec<PathBuf>)> = Vec::new();
        for e in std::fs::read_dir(dir).map_err(io(dir))? {
            let e = e.map_err(io(dir))?;
            let p = e.path();
            if !p.is_dir() {
                continue;
            }
            let mut files: Vec<PathBuf> = std::fs::read_dir(&p)
                .map_err(io(&p))?
                .filter_map(|f| f.ok().map(|f| f.path()))
                .filter(|f| f.extension().is_some_and(|x| x.eq_ignore_ascii_case("pcd")))
                .collect();
            if files.is_empty() {
                continue;
            }
            files.sort_by_key(|f| file_key(f));
            classes.push((e.file_name().to_string_lossy().into_owned(), files));
        }
        classes.sort_by(|a, b| a.0.cmp(&b.0));
        if classes.is_empty() {
            return Err(DatasetError::Empty(dir.to_path_buf()));
        }
        let mut h = Sha256::new();
        let mut samples = Vec::new();
        let mut names = Vec::new();
        for (name, files) in classes {
            let label = names.len();
            let mut any = false;
            for (i, f) in files.iter().enumerate() {
                if !keep(&name, i) {
                    continue;
                }
                any = true;
                let bytes = std::fs::read(f).map_err(io(f))?;
                h.update(name.as_bytes());
                h.update([0]);
                h.update(f.file_name().unwrap().to_string_lossy().as_bytes());
                h.update([0]);
                h.update((bytes.len() as u64).to_le_bytes());
                h.update(&bytes);
                let cloud = read_cloud(&bytes, f)?;
                let cloud = cloud.valid_only();
                let up = cph::fallback_up(&cloud.points);
                samples.push(Sample {
                    label,
                    path: f.clone(),
                    points: cloud.points,
                    colors: cloud.colors,
                    up,
                    source: 0,
                });
            }
            if any {
                names.push(name);
            }
        }
        if samples.is_empty() {
            return Err(DatasetError::Empty(dir.to_path_buf()));
        }
        shared_camera_up(&mut samples);
        let hash = format!("{:x}", h.finalize());
        let mut per_class = std::collections::BTreeMap::new();
        for s in &samples {
            *per_class.entry(names[s.label].clone()).or_insert(0) += 1;
        }
        Ok(Dataset {
            root: dir.to_path_buf(),
            classes: names,
            samples,
            sources: vec![Source {
                path: dir.display().to_string(),
                role: SourceRole::Data,
                hash: hash.clone(),
                per_class,
            }],
            hash,
        })
    }

    /// Loads several source folders (each as [`Dataset::load`]) into one dataset: the classes
    /// are the union of their class names (sorted), every sample remembers its source, and
    /// camera-frame clouds share a table normal only within their own source (one fixed camera
    /// per recording). At most one source may be the site.
    pub fn load_sources(sources: &[(PathBuf, SourceRole)]) -> Result<Dataset, DatasetError> {
        // The same clouds in two sources would sit on both sides of every held-out split.
        let mut seen: Vec<(PathBuf, &Path)> = Vec::new();
        for (p, _) in sources {
            let real = std::fs::canonicalize(p).map_err(io(p))?;
            if let Some((_, first)) = seen.iter().find(|(r, _)| *r == real) {
                return Err(DatasetError::Sources(format!(
                    "{} and {} are the same folder; give each source once",
                    first.display(),
                    p.display()
                )));
            }
            seen.push((real, p));
        }
        let parts = sources
            .iter()
            .map(|(p, role)| {
                let mut d = Dataset::load(p)?;
                d.sources[0].role = *role;
                Ok(d)
            })
            .collect::<Result<Vec<_>, DatasetError>>()?;
        Dataset::merge(parts)
    }

    /// Several single-source datasets as one (see [`Dataset::load_sources`]); one dataset is
    /// returned as it is.
    pub fn merge(mut parts: Vec<Dataset>) -> Result<Dataset, DatasetError> {
        if parts.len() == 1 {
            return Ok(parts.pop().expect("one part"));
        }
        let Some(first) = parts.first() else {
            return Err(DatasetError::Empty(PathBuf::new()));
        };
        let root = first.root.clone();
        let sites = parts
            .iter()
            .flat_map(|d| &d.sources)
            .filter(|s| s.role == SourceRole::Site)
            .count();
        if sites > 1 {
            return Err(DatasetError::Sources(format!(
                "{sites} site sources; a model is calibrated for one site"
            )));
        }
        let mut classes: Vec<String> = parts.iter().flat_map(|d| d.classes.clone()).collect();
        classes.sort();
        classes.dedup();
        let mut h = Sha256::new();
        let mut samples = Vec::new();
        let mut sources = Vec::new();
        for d in parts {
            let base = sources.len();
            for src in d.sources {
                h.update(format!("{:?}", src.role).as_bytes());
                h.update([0]);
                h.update(src.hash.as_bytes());
                h.update([0]);
                sources.push(src);
            }
            for mut s in d.samples {
                let name = &d.classes[s.label];
                s.label = classes.binary_search(name).expect("class in the union");
                s.source += base;
                samples.push(s);
            }
        }
        Ok(Dataset {
            root,
            classes,
            samples,
            hash: format!("{:x}", h.finalize()),
            sources,
        })
    }

    /// True when the dataset has a site source.
    pub fn has_site(&self) -> bool {
        self.sources.iter().any(|s| s.role == SourceRole::Site)
    }

    /// Per sample: is it from the site source.
    pub fn site_mask(&self) -> Vec<bool> {
        self.samples
            .iter()
            .map(|s| {
                self.sources
                    .get(s.source)
                    .is_some_and(|src| src.role == SourceRole::Site)
            })
            .collect()
    }

    /// Samples per class.
    pub fn counts(&self) -> Vec<usize> {
        let mut c = vec![0; self.classes.len()];
        for s in &self.samples {
            c[s.label] += 1;
        }
        c
    }
}

/// Least spread (m) the camera-frame centroids need along the table's two directions before
/// a plane is fitted through them.
pub const MIN_TABLE_SPREAD: f64 = 0.05;

/// The clouds [`cph::fallback_up`] found in a camera frame were all recorded by one fixed camera
/// (the atwork profiles' training clouds), so they share one table normal, and "towards the
/// camera" is only a per-cloud guess of it, off by the camera's tilt. The objects lie on the
/// table, so their centroids lie close to a plane parallel to it: when there are at least 3 such
/// clouds spread over ≥ [`MIN_TABLE_SPREAD`] in two directions, their `up` becomes that plane's
/// normal (PCA of the centroids, smallest axis), oriented towards the camera. Returns the normal
/// used, if any.
pub fn shared_camera_up(samples: &mut [Sample]) -> Option<[f32; 3]> {
    let cam: Vec<usize> = (0..samples.len())
        .filter(|&i| samples[i].up != [0.0, 0.0, 1.0])
        .collect();
    if cam.len() < 3 {
        return None;
    }
    let centroids: Vec<[f32; 3]> = cam
        .iter()
        .map(|&i| {
            let p = &samples[i].points;
            let n = p.len().max(1) as f64;
            let mut c = [0.0f64; 3];
            for q in p {
                for k in 0..3 {
                    c[k] += q[k] as f64 / n;
                }
            }
            [c[0] as f32, c[1] as f32, c[2] as f32]
        })
        .collect();
    let pca = crate::features::Pca::fit(&centroids);
    if pca.eigenvalues[1].sqrt() < MIN_TABLE_SPREAD {
        return None;
    }
    let a = pca.axes[2];
    let mut n = [a[0] as f32, a[1] as f32, a[2] as f32];
    let c = pca.centroid;
    // Towards the camera (the origin of the camera frame).
    if (n[0] as f64) * c[0] + (n[1] as f64) * c[1] + (n[2] as f64) * c[2] > 0.0 {
        n = [-n[0], -n[1], -n[2]];
    }
    for &i in &cam {
        samples[i].up = n;
    }
    Some(n)
}

fn read_cloud(
    bytes: &[u8],
    path: &Path,
) -> Result<crate::geometry::pointcloud::PointCloud, DatasetError> {
    crate::formats::pcd::parse_named(bytes, &path.display().to_string())
        .map(|f| f.cloud)
        .map_err(|e| DatasetError::Pcd {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })
}

/// Smallest distance between two points of a cloud (sort-and-sweep along x), None below 2
/// points.
fn min_spacing(points: &[[f32; 3]]) -> Option<f32> {
    if points.len() < 2 {
        return None;
    }
    let mut p: Vec<[f32; 3]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let mut best = f32::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let dx = p[j][0] - p[i][0];
            if dx >= best {
                break;
            }
            let d = crate::geometry::vec3::dist2(p[j], p[i]).sqrt();
            if d > 0.0 && d < best {
                best = d;
            }
        }
    }
    best.is_finite().then_some(best)
}

/// Fraction of the points that have another point within `r`.
fn fraction_with_neighbour(points: &[[f32; 3]], r: f32) -> f32 {
    use std::collections::HashMap;
    let key = |p: &[f32; 3]| {
        [
            (p[0] / r).floor() as i64,
            (p[1] / r).floor() as i64,
            (p[2] / r).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    let mut n = 0usize;
    for (i, p) in points.iter().enumerate() {
        let k = key(p);
        let mut found = false;
        'cells: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        for &j in v {
                            let q = &points[j];
                            let d2 = (p[0] - q[0]).powi(2)
                                + (p[1] - q[1]).powi(2)
                                + (p[2] - q[2]).powi(2);
                            if j != i && d2 <= r * r {
                                found = true;
                                break 'cells;
                            }
                        }
                    }
                }
            }
        }
        n += found as usize;
    }
    n as f32 / points.len().max(1) as f32
}

/// The voxel leaf (m) of a dataset whose clouds are occupied-voxel points (every point the
/// centre of one cell of a common-size lattice, in any orientation), or None.
///
/// Per cloud of ≥ 10 points: the smallest point spacing `s` and the fraction of points with a
/// neighbour within 1.01·s. A lattice makes `s` the same leaf in every cloud (to float
/// rounding) and gives almost every point a face neighbour at exactly that distance; voxel
/// centroids or raw sensor points give spacings that vary from cloud to cloud. The leaf is the
/// median spacing (rounded to 10 µm) when ≥ 90 % of the clouds agree with it within 1 % and
/// the median neighbour fraction is ≥ 0.9.
pub fn lattice_leaf(ds: &Dataset) -> Option<f32> {
    let mut spacing = Vec::new();
    let mut frac = Vec::new();
    for s in ds.samples.iter().filter(|s| s.points.len() >= 10) {
        let Some(d) = min_spacing(&s.points) else {
            continue;
        };
        spacing.push(d);
        frac.push(fraction_with_neighbour(&s.points, d * 1.01));
    }
    if spacing.is_empty() {
        return None;
    }
    let median = |v: &mut Vec<f32>| {
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let leaf = median(&mut spacing.clone());
    let agree = spacing
        .iter()
        .filter(|&&d| (d - leaf).abs() <= 0.01 * leaf)
        .count();
    if (agree as f32) < 0.9 * spacing.len() as f32 || median(&mut frac) < 0.9 {
        return None;
    }
    Some((leaf * 1e5).round() / 1e5)
}
