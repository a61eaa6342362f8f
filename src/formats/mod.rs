//! File formats: this project's recording format ([`recording`], with [`bitpack`] for its
//! depth/colour residual codec), PCD point-cloud files ([`pcd`], with [`lzf`] for
//! `binary_compressed`), organized PCD frames turned into recordings ([`import`]), and where the
//! real datasets are found ([`datasets`]); [`file`](mod@file) reads a named file only if it is a regular
//! file within a size limit; [`json_bounds`] reads untrusted JSON without building more than
//! a budget allows.

pub mod bitpack;
pub mod datasets;
pub mod file;
pub mod import;
pub mod json_bounds;
pub mod lzf;
pub mod pcd;
pub mod recording;
