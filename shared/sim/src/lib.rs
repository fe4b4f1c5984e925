//! Simulated buildings with ground truth for lintel.
//!
//! - [`building`]: seeded floor-plan generator (corridors, rooms, doors,
//!   clutter, glass) producing labelled line primitives;
//! - [`raycast`]: uniform-grid DDA ray caster over those primitives;
//! - [`trajectory`]: a drive through every corridor with true poses;
//! - [`laser`]: noisy laser scans along it;
//! - [`ground_truth`]: the JSON ground truth and the labelling of extracted
//!   segments against it;
//! - [`segment_csv`]: the primitives as a CSV segment map.
//!
//! This crate knows nothing of MCAP or the bus: it produces plain structs.

pub mod building;
pub mod ground_truth;
pub mod laser;
pub mod params;
pub mod raycast;
pub mod segment_csv;
pub mod trajectory;

pub use building::{generate_building, Building, Corridor, Primitive, PrimitiveKind};
pub use ground_truth::{label_by_length, label_segment, GroundTruth, GroundTruthError};
pub use laser::{Laser, SimScan};
pub use params::{BuildingParams, LaserParams, Layout, ParamError, TrajectoryParams};
pub use raycast::{Hit, RayCaster};
pub use trajectory::{plan_trajectory, Trajectory};

use serde::{Deserialize, Serialize};

/// Everything a simulation run is made from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimParams {
    pub building: BuildingParams,
    pub laser: LaserParams,
    pub trajectory: TrajectoryParams,
}

impl SimParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        self.building.validate()?;
        self.laser.validate()?;
        self.trajectory.validate()
    }
}

/// A building, its ray-cast index and the poses of a drive through it;
/// iterate [`Simulation::scans`] to get the scans one by one.
pub struct Simulation {
    pub seed: u64,
    pub params: SimParams,
    pub building: Building,
    pub caster: RayCaster,
    pub trajectory: Trajectory,
    /// `(stamp_ns, true pose)` of every scan.
    pub poses: Vec<(u64, geometry::Pose2)>,
}

impl Simulation {
    /// Generate the building, index it and plan the drive.
    pub fn new(params: SimParams, seed: u64) -> Result<Self, ParamError> {
        params.validate()?;
        let building = generate_building(&params.building, seed)?;
        let caster = RayCaster::new(&building.primitives);
        let trajectory = plan_trajectory(&building, &params.trajectory, seed)?;
        let poses = trajectory.poses(&params.trajectory);
        Ok(Simulation {
            seed,
            params,
            building,
            caster,
            trajectory,
            poses,
        })
    }

    /// The ground truth, with all parameters recorded.
    pub fn ground_truth(&self) -> GroundTruth {
        let params = serde_json::to_value(&self.params).expect("parameters serialise to JSON");
        GroundTruth::from_building(&self.building, self.seed, params)
    }

    /// The scans, in time order, computed lazily.
    pub fn scans(&self) -> impl ExactSizeIterator<Item = SimScan> + '_ {
        let mut laser = Laser::new(&self.caster, &self.params.laser, self.seed)
            .expect("laser parameters validated");
        self.poses
            .iter()
            .map(move |&(stamp, pose)| laser.scan(stamp, pose))
    }
}
