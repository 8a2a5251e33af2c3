//! The DTSIL trajectory buffer (paper §3.2–3.3, Appendix A, B, I) and the service that runs
//! it for actors, learner and probe.

pub mod buffer;
pub mod core;
pub mod departures;
pub mod hosts;
pub mod jsonl;
pub mod ledger;
pub mod persist;
pub mod rank;
pub mod report;
pub mod rooms;
pub mod sampling;
pub mod service;
pub mod sum_tree;
