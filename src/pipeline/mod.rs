//! The engine: stages, cache keys, the content-addressed store, Parquet I/O,
//! scene loading and units. It never sees a stage's physics.

pub mod canonical;
pub mod checkpoint;
pub mod error;
pub mod inspect;
pub mod interrupt;
pub mod lock;
pub mod material;
pub mod parquet_io;
pub mod progress;
pub mod runner;
pub mod scene;
pub mod stage;
pub mod store;
pub mod sweep;
pub mod table;
pub mod units;
pub mod verify;

pub use error::{EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_RUN_FAILED, Error, ParamError, SceneError, StageError, StoreError};
pub use material::Material;
pub use progress::Progress;
pub use runner::{Mode, Outcome, RunOptions, Status, run_scene, run_scene_with};
pub use scene::Scene;
pub use stage::{Adapter, ConfigError, DynStage, Report, SceneContext, Slot, Stage, StageIo};
pub use store::Store;
