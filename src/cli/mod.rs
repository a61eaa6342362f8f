//! One module per subcommand.
pub mod bench;
pub mod bench_classify;
pub mod bench_pipeline;
pub mod bench_segment;
pub mod bench_soak;
pub mod control;
pub mod demo;
pub mod eval;
pub mod gen_fixture;
pub mod import;
pub mod probe;
pub mod record;
pub mod run;
pub mod segment;
pub mod status;
pub mod train;
pub mod watch;
