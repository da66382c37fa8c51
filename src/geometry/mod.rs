//! Geometry shared by every stage: the one vector type ([`Vec3`]), the one
//! periodic box ([`PeriodicBox`], owner of wrap and minimum image), the one
//! bed ([`Bed`], validated in one place), the one uniform cell grid
//! ([`CellGrid`], [`CellList`]), the one neighbour-pair list by particle id
//! ([`ContactPairs`]) and the one random sequential insertion of
//! non-overlapping spheres ([`SphereInsertion`]).

mod bed;
mod grid;
mod insertion;
mod pairs;
mod periodic;
mod vector;

pub use bed::{Bed, BedError, IdSlots, ParticleFault};
pub use grid::{AxisNeighbours, CellGrid, CellList};
pub use insertion::SphereInsertion;
pub use pairs::{ContactPair, ContactPairs, PairsError, for_each_pair};
pub use periodic::{min_image_coord, period_shift, wrap_coord, PeriodicBox, FLOOR_Z_M};
pub use vector::Vec3;
