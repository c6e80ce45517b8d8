//! TriFinger task geometry: constants, reward and success (TRIFINGER.md section 5).

pub mod keypoints;
pub mod kinematics;
pub mod reward;
pub mod rotation;

pub use rotation::Rotation;

/// Half the side of the cube (m); also the height of a push goal above the table.
pub const CUBE_HALF_SIDE_M: f32 = 0.0325;
/// Radius of the arena (m).
pub const ARENA_RADIUS_M: f32 = 0.195;
/// Position error under which a step counts as a success (m).
pub const SUCCESS_DISTANCE_M: f32 = 0.02;
/// Orientation error under which a lift step counts as a success (rad): 22 degrees.
pub const SUCCESS_ORIENTATION_RAD: f32 = 22.0 * std::f32::consts::PI / 180.0;
/// Duration of one control step (s): 50 Hz control.
pub const STEP_DT_S: f32 = 0.02;
/// Number of fingers on the TriFinger robot.
pub const N_FINGERS: usize = 3;
/// Joints per finger (upper, middle, lower).
pub const JOINTS_PER_FINGER: usize = 3;
/// Dimension of the action (joint torques of the three fingers).
pub const ACTION_DIM: usize = N_FINGERS * JOINTS_PER_FINGER;
/// Number of cube keypoints (corners).
pub const N_KEYPOINTS: usize = 8;
/// Torque limit of every joint, which bounds the action and the previous-action field (N m).
pub const MAX_TORQUE_NM: f32 = 0.397;
