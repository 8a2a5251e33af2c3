//! What a user looks at after (or during) a run: learning curves ([`plot`]) and the buffer's
//! coverage pictures ([`coverage`]), drawn by `dtsil-plot`.

pub mod coverage;
mod error;
pub mod plot;

pub use error::Error;
