//! pbfsim: particle-scale simulation of the heating phase of polymer powder bed
//! fusion. See README.md for the stage graph and artifact schemas.

pub mod analysis;
pub mod bench;
pub mod dem;
pub mod geometry;
pub mod heap;
pub mod optics;
pub mod pipeline;
pub mod raytrace;
pub mod rng;
pub mod sinter;
pub mod stages;
pub mod thermal;
