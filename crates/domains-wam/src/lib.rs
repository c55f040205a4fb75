#![doc = include_str!("../README.md")]

pub mod arm;
pub mod config;
pub mod continuous;
pub mod demonstrator;
pub mod error;
pub mod generate;
pub mod geometry;
pub mod ik;
pub mod ioc;
pub mod kinematics;
pub mod metrics;
pub mod projection;
pub mod roadmap;
pub mod roadmap_scene;
pub mod roadmap_smooth;
pub mod scene;
pub mod trajectory;
pub mod world;

pub use arm::{Arm, ArmPose, Attachment, CapsuleSpec, MAX_CAPSULES, WAM_CAPSULES, WAM_SELF_PAIRS};
pub use config::{Config, DOF, JointLimits, WAM_LOWER, WAM_UPPER};
pub use continuous::{ContinuousModel, ContinuousParams, ProgressProfile, ValidContinuousParams};
pub use error::{Error, Result};
pub use generate::{SceneParams, ValidSceneParams, generate_scene};
pub use geometry::{Capsule, Obb, Segment};
pub use ik::{IkGoal, IkOrientation, IkParams, ValidIkParams};
pub use kinematics::{Frame, Frames, WAM_DH, forward, roll_pitch_yaw, tilt_deviation};
pub use metrics::{
    CollisionReport, Evaluation, Reference, TaskEvaluator, TaskParams, TaskScore, ValidTaskParams,
};
pub use scene::{BoxShape, Scene, SceneFormat, Task, load_scene, write_scene};
pub use trajectory::{
    Demonstration, Trajectory, load_demonstration, load_demonstrations, load_trajectory,
    write_demonstration, write_trajectory,
};
pub use world::{Clearance, CollisionWorld, ObjectId};
