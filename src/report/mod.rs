//! Report output for the offline commands (`experiment --plot`, `analyze
//! --plot`, `report --plot`): CSV tables and SVG figures drawn with
//! `plotters`. Never on the cycle path.

pub mod analysis_plots;
pub mod csv;
pub mod figures;
pub mod plot;
