//! What a user looks at after (or during) a run: learning curves ([`plot`]), the buffer's
//! coverage pictures ([`coverage`]) and tables of runs' results ([`table`]), made by
//! `dtsil-plot`.

pub mod coverage;
mod error;
pub mod plot;
pub mod table;

pub use error::Error;
