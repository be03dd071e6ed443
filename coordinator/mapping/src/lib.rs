//! Phase 2, map build: point-cloud readers and the pipeline from a photogrammetric cloud to the
//! low-complexity [`vigna_domain::map::VineyardMap`] (rows, meshes, occupancy grid).
//!
//! Pure library: no async, no clock (except in [`bench`]), seeded randomness.
//!
//! - [`cloud`]: the compact cloud, `f32` points relative to an `f64` offset (12 bytes a point).
//! - [`readers`]: PLY (ASCII, binary LE/BE), LAS/LAZ (the `las` crate), XYZ/CSV text, streamed.
//! - [`simulate`]: a simulated photogrammetric cloud of a scenario inside capture footprints.
//! - [`geom`]: hull and the minimum-area enclosing c-gon of a cross-section (eq. 21).
//! - [`pipeline`]: ground model, canopy band, unsupervised row orientation and spacing, rows,
//!   centre lines and ends, the eq.-21 mesh (section 3), the occupancy grid with the row-end
//!   virtual obstacles and turning areas (section 3.1), and [`pipeline::build_map`].
//! - [`plot`]: SVG plots of the rows over the cloud and of the grid (the paper's Figs. 14–15).
//! - [`quality`]: figures against the scenario's ground truth (report.json's `map` section).
//! - [`bench`]: the 1 ha, 1500 points/m² throughput and peak-memory benchmark.

// Coordinates are small fixed arrays indexed by axis alongside other arrays.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod cloud;
pub mod geom;
pub mod pipeline;
pub mod plot;
pub mod quality;
pub mod readers;
pub mod simulate;

pub use cloud::{Bounds, PointCloud};
pub use pipeline::{MapConfig, MapError, MapFigures, Stage, build_map, build_map_with_progress};
pub use quality::{QualityFigures, quality};
pub use readers::{ReadError, read_cloud};
pub use simulate::{SimConfig, simulate_cloud};
