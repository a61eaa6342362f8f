//! `xtiond bench ...`: each benchmark lives in its own module.

#[derive(clap::Subcommand)]
pub enum Command {
    /// Segmentation: per-stage and total p50/p99 over the inputs.
    Segment(super::bench_segment::Args),
    /// Features + classification per cluster.
    Classify(ClassifyArgs),
    /// Frame-in -> detections-published latency on a recording.
    Pipeline(PipelineArgs),
}

pub use super::bench_classify::Args as ClassifyArgs;
#[derive(clap::Args)]
pub struct PipelineArgs {}

pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Segment(a) => super::bench_segment::run(a),
        Command::Classify(a) => super::bench_classify::run(a),
        Command::Pipeline(_) => {
            anyhow::bail!("not implemented yet")
        }
    }
}
