//! The study (issue #5): the paper's experiments and beyond, speed
//! charted against accuracy. It depends on the render API
//! ([`crate::frame`], [`crate::prepare`]) and never the reverse.
//!
//! - [`sweep`]: the job plan and its runner;
//! - [`results`]: results.csv, the one file everything else reads;
//! - [`charts`]: every chart from results.csv;
//! - [`model`]: the cost model, its calibration and validation;
//! - [`report`]: the Markdown report, every reading computed from the data;
//! - [`verify`]: the renderer's own convergence orders on an analytic field.
pub mod charts;
pub mod model;
pub mod report;
pub mod results;
pub mod sweep;
pub mod verify;
