//! Where results go: the streamed CSV of metrics, its metadata file, and instance traces.

pub mod csv_sink;
pub mod human;
pub mod meta;
pub mod trace;

pub use csv_sink::CsvSink;
pub use meta::RunMeta;
pub mod side;
