//! `xtiond bench ...`: each benchmark lives in its own module.

#[derive(clap::Subcommand)]
pub enum Command {
    /// Segmentation: per-stage and total p50/p99 over the inputs.
    Segment(SegmentArgs),
    /// Features + classification per cluster.
    Classify(ClassifyArgs),
    /// Frame-in -> detections-published latency on a recording.
    Pipeline(super::bench_pipeline::PipelineArgs),
    /// The output frame's transform per frame (camera, table, base).
    Frame(super::bench_frame::Args),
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
        Command::Frame(a) => super::bench_frame::run(a),
    }
}
