//! Observation layouts: every field of the flattened TriFinger observation, with its range, its
//! geometric role and its bounds.
//!
//! The tables in this file are the only place where observation indices are written down: every
//! other module asks the [`Layout`] for a field by [`FieldName`]. Ranges are not literals either:
//! they follow from the order and length of the fields, so a table cannot disagree with itself.
//! The orders follow TRIFINGER.md section 3 (flattened dict, keys sorted; RRC22 puts the desired
//! goal before the camera block).

use std::ops::Range;

use serde::{Deserialize, Serialize};

pub use crate::trifinger::{ACTION_DIM, JOINTS_PER_FINGER, MAX_TORQUE_NM, N_FINGERS, N_KEYPOINTS};

/// The manipulation task, which fixes the goal representation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Push the cube to a goal position on the table; goals are 3-D positions.
    Push,
    /// Lift the cube to a goal pose; goals are the 8 keypoints of the cube.
    Lift,
    /// Not a TriFinger task: data of another robot (a LeRobot dataset), whose observation is a
    /// list of named features without geometry.
    Generic,
}

impl Task {
    /// Lower-case name as used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::Push => "push",
            Task::Lift => "lift",
            Task::Generic => "generic",
        }
    }

    /// Whether this is one of the TriFinger tasks (the symmetry, the kinematic checks and the 3D
    /// arena apply).
    pub fn is_trifinger(self) -> bool {
        self != Task::Generic
    }
}

/// Which release's field order the flattened observation uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LayoutKind {
    /// trifinger_rl_datasets v1 (Zarr in LMDB).
    V1,
    /// rrc_2022_datasets (HDF5), desired goal before the camera block.
    Rrc22,
    /// A LeRobot v3.0 dataset's features, in the order the reader chose them.
    #[serde(rename = "lerobot")]
    LeRobot,
}

impl LayoutKind {
    /// Lower-case name as used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LayoutKind::V1 => "v1",
            LayoutKind::Rrc22 => "rrc22",
            LayoutKind::LeRobot => "lerobot",
        }
    }
}

/// What a field is geometrically; the symmetry and the clip are derived from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Three joint-space 3-vectors, one per finger (joint positions, torques, actions).
    PerFinger3,
    /// One scalar per finger (fingertip force).
    PerFingerScalar,
    /// One world-frame 3-vector per finger (fingertip position, velocity).
    PerFingerSpatial,
    /// One world-frame point (object position, a push goal).
    SpatialPoint,
    /// A set of world-frame points (the 8 cube keypoints).
    PointSet,
    /// A unit quaternion in (x, y, z, w) order.
    Quaternion,
    /// A scalar that no rotation changes (robot id, camera delay and confidence).
    InvariantScalar,
}

/// The name of a field of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FieldName {
    /// The achieved goal: object position (push) or keypoints (lift).
    AchievedGoal,
    /// The action applied at the previous step.
    PreviousAction,
    /// Camera confidence of the object pose estimate.
    CameraConfidence,
    /// Camera delay of the object pose estimate (s).
    CameraDelay,
    /// The 8 keypoints of the cube (m).
    ObjectKeypoints,
    /// The cube orientation quaternion (x, y, z, w).
    ObjectOrientation,
    /// The cube position (m).
    ObjectPosition,
    /// The desired goal: a position (push) or keypoints (lift).
    DesiredGoal,
    /// Fingertip force sensor reading, one per finger.
    FingertipForce,
    /// Fingertip positions in the world frame (m).
    FingertipPosition,
    /// Fingertip velocities in the world frame (m/s).
    FingertipVelocity,
    /// Joint positions (rad).
    JointPosition,
    /// Identifier of the robot (0 in simulation).
    RobotId,
    /// Joint torques (N m).
    JointTorque,
    /// Joint velocities (rad/s).
    JointVelocity,
}

impl FieldName {
    /// Every field name, in a stable order (the v1 order).
    pub const ALL: [FieldName; 15] = [
        FieldName::AchievedGoal,
        FieldName::PreviousAction,
        FieldName::CameraConfidence,
        FieldName::CameraDelay,
        FieldName::ObjectKeypoints,
        FieldName::ObjectOrientation,
        FieldName::ObjectPosition,
        FieldName::DesiredGoal,
        FieldName::FingertipForce,
        FieldName::FingertipPosition,
        FieldName::FingertipVelocity,
        FieldName::JointPosition,
        FieldName::RobotId,
        FieldName::JointTorque,
        FieldName::JointVelocity,
    ];

    /// The snake_case name used in documents and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            FieldName::AchievedGoal => "achieved_goal",
            FieldName::PreviousAction => "previous_action",
            FieldName::CameraConfidence => "camera_confidence",
            FieldName::CameraDelay => "camera_delay",
            FieldName::ObjectKeypoints => "object_keypoints",
            FieldName::ObjectOrientation => "object_orientation",
            FieldName::ObjectPosition => "object_position",
            FieldName::DesiredGoal => "desired_goal",
            FieldName::FingertipForce => "fingertip_force",
            FieldName::FingertipPosition => "fingertip_position",
            FieldName::FingertipVelocity => "fingertip_velocity",
            FieldName::JointPosition => "joint_position",
            FieldName::RobotId => "robot_id",
            FieldName::JointTorque => "joint_torque",
            FieldName::JointVelocity => "joint_velocity",
        }
    }
}

/// Lower and upper bound of a field, repeating a per-component pattern over the field.
///
/// The official loader clips every observation to the observation-space bounds
/// (TRIFINGER.md section 4); a pattern of length 3 over a 9-long field repeats per finger or per
/// point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower bound pattern.
    pub low: &'static [f32],
    /// Upper bound pattern.
    pub high: &'static [f32],
}

impl Bounds {
    /// The bound of component `i` of a field.
    pub fn at(&self, i: usize) -> (f32, f32) {
        (self.low[i % self.low.len()], self.high[i % self.high.len()])
    }
}

const JOINT_POSITION_BOUNDS: Bounds = Bounds {
    low: &[-0.33, 0.0, -2.7],
    high: &[1.0, 1.57, 0.0],
};
const JOINT_VELOCITY_BOUNDS: Bounds = Bounds {
    low: &[-10.0],
    high: &[10.0],
};
const TORQUE_BOUNDS: Bounds = Bounds {
    low: &[-MAX_TORQUE_NM],
    high: &[MAX_TORQUE_NM],
};
const FORCE_BOUNDS: Bounds = Bounds {
    low: &[0.0],
    high: &[1.0],
};
const FINGERTIP_POSITION_BOUNDS: Bounds = Bounds {
    low: &[-0.6, -0.6, 0.0],
    high: &[0.6, 0.6, 0.6],
};
const FINGERTIP_VELOCITY_BOUNDS: Bounds = Bounds {
    low: &[-5.0],
    high: &[5.0],
};
const ROBOT_ID_BOUNDS: Bounds = Bounds {
    low: &[0.0],
    high: &[20.0],
};
const OBJECT_POSITION_BOUNDS: Bounds = Bounds {
    low: &[-0.3, -0.3, 0.0],
    high: &[0.3, 0.3, 0.3],
};
const ORIENTATION_BOUNDS: Bounds = Bounds {
    low: &[-1.0],
    high: &[1.0],
};
const DELAY_BOUNDS: Bounds = Bounds {
    low: &[0.0],
    high: &[0.3],
};
const CONFIDENCE_BOUNDS: Bounds = Bounds {
    low: &[0.0],
    high: &[1.0],
};
const KEYPOINT_BOUNDS: Bounds = Bounds {
    low: &[-0.6, -0.6, 0.0],
    high: &[0.6, 0.6, 0.3],
};

/// One field of the flattened observation.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Its name.
    pub name: FieldName,
    /// The columns it occupies.
    pub range: Range<usize>,
    /// Its geometric role.
    pub role: Role,
    /// Its bounds (the official clip).
    pub bounds: Bounds,
}

impl Field {
    /// Number of columns.
    pub fn len(&self) -> usize {
        self.range.len()
    }

    /// Whether the field has no columns (never true for the built-in layouts).
    pub fn is_empty(&self) -> bool {
        self.range.is_empty()
    }
}

/// A named block of columns of the observation or the action: a TriFinger field under its
/// snake_case name, or a feature of a LeRobot dataset (`observation.state`).
#[derive(Debug, Clone, PartialEq)]
pub struct Feature {
    /// The feature's name as the source spells it.
    pub name: String,
    /// The columns it occupies.
    pub range: Range<usize>,
    /// One name per column where the source gives them (LeRobot's `names`), else empty.
    pub component_names: Vec<String>,
}

/// One name per column of `features`: the source's component names where it gave them, else
/// `<feature>.<i>` (what a LeRobot export writes as `names`, and what the reader matches a
/// TriFinger field order by).
pub fn component_names(features: &[Feature]) -> Vec<String> {
    features
        .iter()
        .flat_map(|f| {
            (0..f.range.len()).map(move |i| match f.component_names.get(i) {
                Some(name) => name.clone(),
                None => format!("{}.{i}", f.name),
            })
        })
        .collect()
}

/// Per-column bounds of a generic layout, from the data or its statistics.
#[derive(Debug, Clone, PartialEq)]
struct GenericSpace {
    obs_low: Vec<f32>,
    obs_high: Vec<f32>,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
}

/// The complete description of one observation layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The task.
    pub task: Task,
    /// The release's field order.
    pub kind: LayoutKind,
    fields: Vec<Field>,
    features: Vec<Feature>,
    actions: Vec<Feature>,
    obs_dim: usize,
    action_dim: usize,
    /// Bounds of a generic layout (`None` for TriFinger, whose bounds are the official space).
    space: Option<GenericSpace>,
}

/// What `Layout::field` answers for a layout without TriFinger fields: no columns.
static NO_FIELD: Field = Field {
    name: FieldName::RobotId,
    range: 0..0,
    role: Role::InvariantScalar,
    bounds: ROBOT_ID_BOUNDS,
};

/// Length, role and bounds of each field for a task (order comes separately).
fn field_spec(task: Task, name: FieldName) -> (usize, Role, Bounds) {
    let goal = match task {
        Task::Push | Task::Generic => (3, Role::SpatialPoint, OBJECT_POSITION_BOUNDS),
        Task::Lift => (N_KEYPOINTS * 3, Role::PointSet, KEYPOINT_BOUNDS),
    };
    match name {
        FieldName::AchievedGoal | FieldName::DesiredGoal => goal,
        FieldName::PreviousAction => (ACTION_DIM, Role::PerFinger3, TORQUE_BOUNDS),
        FieldName::CameraConfidence => (1, Role::InvariantScalar, CONFIDENCE_BOUNDS),
        FieldName::CameraDelay => (1, Role::InvariantScalar, DELAY_BOUNDS),
        FieldName::ObjectKeypoints => (N_KEYPOINTS * 3, Role::PointSet, KEYPOINT_BOUNDS),
        FieldName::ObjectOrientation => (4, Role::Quaternion, ORIENTATION_BOUNDS),
        FieldName::ObjectPosition => (3, Role::SpatialPoint, OBJECT_POSITION_BOUNDS),
        FieldName::FingertipForce => (N_FINGERS, Role::PerFingerScalar, FORCE_BOUNDS),
        FieldName::FingertipPosition => (
            N_FINGERS * 3,
            Role::PerFingerSpatial,
            FINGERTIP_POSITION_BOUNDS,
        ),
        FieldName::FingertipVelocity => (
            N_FINGERS * 3,
            Role::PerFingerSpatial,
            FINGERTIP_VELOCITY_BOUNDS,
        ),
        FieldName::JointPosition => (ACTION_DIM, Role::PerFinger3, JOINT_POSITION_BOUNDS),
        FieldName::RobotId => (1, Role::InvariantScalar, ROBOT_ID_BOUNDS),
        FieldName::JointTorque => (ACTION_DIM, Role::PerFinger3, TORQUE_BOUNDS),
        FieldName::JointVelocity => (ACTION_DIM, Role::PerFinger3, JOINT_VELOCITY_BOUNDS),
    }
}

/// The robot block: sorted keys of robot_observation, at the end of the vector in both releases.
const ROBOT_BLOCK: [FieldName; 7] = [
    FieldName::FingertipForce,
    FieldName::FingertipPosition,
    FieldName::FingertipVelocity,
    FieldName::JointPosition,
    FieldName::RobotId,
    FieldName::JointTorque,
    FieldName::JointVelocity,
];

/// The camera (object) block, sorted keys of camera_observation.
const CAMERA_BLOCK: [FieldName; 5] = [
    FieldName::CameraConfidence,
    FieldName::CameraDelay,
    FieldName::ObjectKeypoints,
    FieldName::ObjectOrientation,
    FieldName::ObjectPosition,
];

fn field_order(kind: LayoutKind) -> Vec<FieldName> {
    let mut order = vec![FieldName::AchievedGoal, FieldName::PreviousAction];
    match kind {
        // A LeRobot layout of TriFinger data is written in the v1 order.
        LayoutKind::V1 | LayoutKind::LeRobot => {
            order.extend(CAMERA_BLOCK);
            order.push(FieldName::DesiredGoal);
        }
        LayoutKind::Rrc22 => {
            order.push(FieldName::DesiredGoal);
            order.extend(CAMERA_BLOCK);
        }
    }
    order.extend(ROBOT_BLOCK);
    order
}

impl Layout {
    /// Builds the layout of a TriFinger task in a release's field order (a generic task or kind
    /// gets the v1 push order: use [`Layout::generic`] for data of other robots).
    pub fn new(task: Task, kind: LayoutKind) -> Self {
        let task = if task.is_trifinger() {
            task
        } else {
            Task::Push
        };
        let kind = if kind == LayoutKind::LeRobot {
            LayoutKind::V1
        } else {
            kind
        };
        let mut fields = Vec::with_capacity(FieldName::ALL.len());
        let mut start = 0;
        for name in field_order(kind) {
            let (len, role, bounds) = field_spec(task, name);
            fields.push(Field {
                name,
                range: start..start + len,
                role,
                bounds,
            });
            start += len;
        }
        let features = fields
            .iter()
            .map(|f| Feature {
                name: f.name.as_str().to_string(),
                range: f.range.clone(),
                component_names: Vec::new(),
            })
            .collect();
        let actions = vec![Feature {
            name: "action".into(),
            range: 0..ACTION_DIM,
            component_names: Vec::new(),
        }];
        Layout {
            task,
            kind,
            fields,
            features,
            actions,
            obs_dim: start,
            action_dim: ACTION_DIM,
            space: None,
        }
    }

    /// The layout of another robot's data: named observation and action features laid end to
    /// end, with per-column bounds (what random-state negatives draw from and the clip keeps).
    ///
    /// The bounds must have one entry per column; `low <= high` is not required of the caller
    /// (a constant column has equal bounds) but a NaN bound is replaced by 0.
    pub fn generic(
        features: Vec<(String, usize, Vec<String>)>,
        actions: Vec<(String, usize, Vec<String>)>,
        obs_bounds: (Vec<f32>, Vec<f32>),
        action_bounds: (Vec<f32>, Vec<f32>),
    ) -> Self {
        fn lay(list: Vec<(String, usize, Vec<String>)>) -> (Vec<Feature>, usize) {
            let mut start = 0;
            let features = list
                .into_iter()
                .map(|(name, len, component_names)| {
                    let f = Feature {
                        name,
                        range: start..start + len,
                        component_names,
                    };
                    start += len;
                    f
                })
                .collect();
            (features, start)
        }
        let (features, obs_dim) = lay(features);
        let (actions, action_dim) = lay(actions);
        let fix = |(mut low, mut high): (Vec<f32>, Vec<f32>), n: usize| {
            low.resize(n, 0.0);
            high.resize(n, 0.0);
            for (l, h) in low.iter_mut().zip(high.iter_mut()) {
                if l.is_nan() {
                    *l = 0.0;
                }
                if h.is_nan() {
                    *h = 0.0;
                }
                if *h < *l {
                    std::mem::swap(l, h);
                }
            }
            (low, high)
        };
        let (obs_low, obs_high) = fix(obs_bounds, obs_dim);
        let (action_low, action_high) = fix(action_bounds, action_dim);
        Layout {
            task: Task::Generic,
            kind: LayoutKind::LeRobot,
            fields: Vec::new(),
            features,
            actions,
            obs_dim,
            action_dim,
            space: Some(GenericSpace {
                obs_low,
                obs_high,
                action_low,
                action_high,
            }),
        }
    }

    /// Whether the layout is a TriFinger one (its fields have geometry).
    pub fn is_trifinger(&self) -> bool {
        self.space.is_none()
    }

    /// Number of action columns (9 for TriFinger).
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The observation's named features in column order (a TriFinger layout names its fields).
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// The action's named features in column order.
    pub fn action_features(&self) -> &[Feature] {
        &self.actions
    }

    /// The feature (observation or action) with this name, and whether it is an action.
    pub fn feature(&self, name: &str) -> Option<(&Feature, bool)> {
        let obs = self
            .features
            .iter()
            .find(|f| f.name == name)
            .map(|f| (f, false));
        obs.or_else(|| {
            self.actions
                .iter()
                .find(|f| f.name == name)
                .map(|f| (f, true))
        })
    }

    /// Per-column lower and upper bounds of the action.
    pub fn action_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        match &self.space {
            Some(space) => (space.action_low.clone(), space.action_high.clone()),
            None => (
                vec![-MAX_TORQUE_NM; ACTION_DIM],
                vec![MAX_TORQUE_NM; ACTION_DIM],
            ),
        }
    }

    /// All four built-in layouts.
    pub fn all() -> [Layout; 4] {
        [
            Layout::new(Task::Push, LayoutKind::V1),
            Layout::new(Task::Push, LayoutKind::Rrc22),
            Layout::new(Task::Lift, LayoutKind::V1),
            Layout::new(Task::Lift, LayoutKind::Rrc22),
        ]
    }

    /// The task whose observation has this many columns, if any.
    pub fn task_for_obs_dim(obs_dim: usize) -> Option<Task> {
        [Task::Push, Task::Lift]
            .into_iter()
            .find(|&task| Layout::new(task, LayoutKind::V1).obs_dim == obs_dim)
    }

    /// Number of observation columns.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The fields in column order.
    pub fn fields(&self) -> &[Field] {
        &self.fields
    }

    /// The field with this name: every TriFinger layout has every field; a generic layout has
    /// none and answers an empty field (no columns), so callers that need TriFinger geometry
    /// check [`Layout::is_trifinger`] first.
    pub fn field(&self, name: FieldName) -> &Field {
        self.fields
            .iter()
            .find(|f| f.name == name)
            .unwrap_or(&NO_FIELD)
    }

    /// The column range of a field.
    pub fn range(&self, name: FieldName) -> Range<usize> {
        self.field(name).range.clone()
    }

    /// The field that contains column `col`.
    pub fn field_at(&self, col: usize) -> Option<&Field> {
        self.fields.iter().find(|f| f.range.contains(&col))
    }

    /// Per-column lower and upper bounds of the observation.
    pub fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        if let Some(space) = &self.space {
            return (space.obs_low.clone(), space.obs_high.clone());
        }
        let mut low = vec![0.0; self.obs_dim];
        let mut high = vec![0.0; self.obs_dim];
        for field in &self.fields {
            for (i, col) in field.range.clone().enumerate() {
                let (lo, hi) = field.bounds.at(i);
                low[col] = lo;
                high[col] = hi;
            }
        }
        (low, high)
    }

    /// Short name such as `push/v1` (`generic/lerobot` for other robots).
    pub fn name(&self) -> String {
        format!("{}/{}", self.task.name(), self.kind.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimensions_match_the_releases() {
        assert_eq!(Layout::new(Task::Push, LayoutKind::V1).obs_dim(), 97);
        assert_eq!(Layout::new(Task::Push, LayoutKind::Rrc22).obs_dim(), 97);
        assert_eq!(Layout::new(Task::Lift, LayoutKind::V1).obs_dim(), 139);
        assert_eq!(Layout::new(Task::Lift, LayoutKind::Rrc22).obs_dim(), 139);
        assert_eq!(Layout::task_for_obs_dim(97), Some(Task::Push));
        assert_eq!(Layout::task_for_obs_dim(139), Some(Task::Lift));
        assert_eq!(Layout::task_for_obs_dim(100), None);
    }

    /// The ranges of TRIFINGER.md section 3, written out once here as the test's golden values.
    #[test]
    fn ranges_match_the_documented_table() {
        let table: [(FieldName, [(usize, usize); 4]); 15] = [
            (FieldName::AchievedGoal, [(0, 3), (0, 3), (0, 24), (0, 24)]),
            (
                FieldName::PreviousAction,
                [(3, 12), (3, 12), (24, 33), (24, 33)],
            ),
            (
                FieldName::CameraConfidence,
                [(12, 13), (15, 16), (33, 34), (57, 58)],
            ),
            (
                FieldName::CameraDelay,
                [(13, 14), (16, 17), (34, 35), (58, 59)],
            ),
            (
                FieldName::ObjectKeypoints,
                [(14, 38), (17, 41), (35, 59), (59, 83)],
            ),
            (
                FieldName::ObjectOrientation,
                [(38, 42), (41, 45), (59, 63), (83, 87)],
            ),
            (
                FieldName::ObjectPosition,
                [(42, 45), (45, 48), (63, 66), (87, 90)],
            ),
            (
                FieldName::DesiredGoal,
                [(45, 48), (12, 15), (66, 90), (33, 57)],
            ),
            (
                FieldName::FingertipForce,
                [(48, 51), (48, 51), (90, 93), (90, 93)],
            ),
            (
                FieldName::FingertipPosition,
                [(51, 60), (51, 60), (93, 102), (93, 102)],
            ),
            (
                FieldName::FingertipVelocity,
                [(60, 69), (60, 69), (102, 111), (102, 111)],
            ),
            (
                FieldName::JointPosition,
                [(69, 78), (69, 78), (111, 120), (111, 120)],
            ),
            (
                FieldName::RobotId,
                [(78, 79), (78, 79), (120, 121), (120, 121)],
            ),
            (
                FieldName::JointTorque,
                [(79, 88), (79, 88), (121, 130), (121, 130)],
            ),
            (
                FieldName::JointVelocity,
                [(88, 97), (88, 97), (130, 139), (130, 139)],
            ),
        ];
        let layouts = Layout::all();
        for (name, ranges) in table {
            for (layout, (a, b)) in layouts.iter().zip(ranges) {
                assert_eq!(layout.range(name), a..b, "{:?} in {}", name, layout.name());
            }
        }
    }

    #[test]
    fn fields_tile_the_observation() {
        for layout in Layout::all() {
            let mut next = 0;
            for f in layout.fields() {
                assert_eq!(f.range.start, next);
                next = f.range.end;
            }
            assert_eq!(next, layout.obs_dim());
            let (low, high) = layout.obs_bounds();
            assert!(low.iter().zip(&high).all(|(l, h)| l < h));
        }
    }

    #[test]
    fn bounds_follow_the_official_space() {
        let layout = Layout::new(Task::Push, LayoutKind::V1);
        let (low, high) = layout.obs_bounds();
        let jp = layout.range(FieldName::JointPosition);
        // Lower joint of finger 120 (second finger, third joint).
        assert_eq!(low[jp.start + 5], -2.7);
        assert_eq!(high[jp.start + 4], 1.57);
        let rid = layout.range(FieldName::RobotId).start;
        assert_eq!((low[rid], high[rid]), (0.0, 20.0));
    }
}
