//! TriFinger task geometry: constants, reward and success (TRIFINGER.md section 5).

pub mod keypoints;
pub mod kinematics;
pub mod reward;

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
