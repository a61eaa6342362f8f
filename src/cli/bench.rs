//! `xtiond bench ...`: each benchmark lives in its own module.

#[derive(clap::Subcommand)]
pub enum Command {
    /// Segmentation: per-stage and total p50/p99 over the inputs.
    Segment(SegmentArgs),
    /// Features + classification per cluster.
    Classify(ClassifyArgs),
    /// Frame-in -> detections-published latency on a recording.
    Pipeline(super::bench_pipeline::PipelineArgs),
    /// Minutes of the whole daemon on a recording: RSS, CPU, drops, latency (one JSON object).
    Soak(super::bench_soak::Args),
}

pub use super::bench_classify::Args as ClassifyArgs;
pub use super::bench_segment::Args as SegmentArgs;

pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Pipeline(a) => super::bench_pipeline::run(a),
        Command::Soak(a) => super::bench_soak::run(a),
        Command::Segment(a) => super::bench_segment::run(a),
        Command::Classify(a) => super::bench_classify::run(a),
    }
}

/// The whole process's CPU time (user + system), seconds.
pub fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes into the struct we own; all-zero is a valid rusage.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

/// The nearest-rank percentile `p` (in [0, 1]) of sorted values (NaN when empty).
pub fn nearest_rank(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() as f64 * p).ceil() as usize).clamp(1, sorted.len()) - 1]
}
