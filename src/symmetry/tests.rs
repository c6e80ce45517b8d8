//! Property tests of the symmetry (seeded, so every run checks the same cases).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

use super::*;
use crate::dataset::layout::{FieldName, Task};
use crate::trifinger::keypoints::{keypoints_from_pose, unit_quaternion};
use crate::trifinger::kinematics::fingertip_positions;
use crate::trifinger::reward::reward;

fn config() -> Config {
    Config {
        cases: 200,
        rng_seed: RngSeed::Fixed(0x5157),
        failure_persistence: None,
        ..Config::default()
    }
}

/// The raw material of a consistent observation.
#[derive(Debug, Clone)]
struct Scene {
    noise: Vec<f32>,
    joints: [f32; 9],
    position: [f32; 3],
    quaternion: [f32; 4],
    goal_position: [f32; 3],
    goal_quaternion: [f32; 4],
    action: [f32; 9],
}

fn quaternion() -> impl Strategy<Value = [f32; 4]> {
    prop::array::uniform4(-1.0f32..1.0).prop_filter_map("non-degenerate", |q| {
        let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        (n > 0.1 && (q[3] / n).abs() > 1e-3).then(|| q.map(|v| v / n))
    })
}

fn scene() -> impl Strategy<Value = Scene> {
    (
        prop::collection::vec(-0.5f32..0.5, 139),
        prop::array::uniform9(-1.5f32..1.5),
        prop::array::uniform3(-0.15f32..0.15),
        quaternion(),
        prop::array::uniform3(-0.15f32..0.15),
        quaternion(),
        prop::array::uniform9(-0.397f32..0.397),
    )
        .prop_map(
            |(noise, joints, position, quaternion, goal_position, goal_quaternion, action)| Scene {
                noise,
                joints,
                position,
                quaternion,
                goal_position,
                goal_quaternion,
                action,
            },
        )
}

/// An observation of `layout` whose geometric fields agree with each other.
fn observation(layout: &Layout, s: &Scene) -> Vec<f32> {
    let mut row = s.noise[..layout.obs_dim()].to_vec();
    let mut set = |name: FieldName, values: &[f32]| {
        row[layout.range(name)].copy_from_slice(values);
    };
    let keypoints = keypoints_from_pose(&s.position, &s.quaternion);
    let goal_keypoints = keypoints_from_pose(&s.goal_position, &s.goal_quaternion);
    set(FieldName::ObjectPosition, &s.position);
    set(FieldName::ObjectOrientation, &s.quaternion);
    set(FieldName::ObjectKeypoints, &keypoints);
    match layout.task {
        Task::Push | Task::Generic => {
            set(FieldName::AchievedGoal, &s.position);
            set(FieldName::DesiredGoal, &s.goal_position);
        }
        Task::Lift => {
            set(FieldName::AchievedGoal, &keypoints);
            set(FieldName::DesiredGoal, &goal_keypoints);
        }
    }
    set(FieldName::JointPosition, &s.joints);
    let tips: Vec<f32> = fingertip_positions(&s.joints)
        .iter()
        .flat_map(|t| t.iter().map(|&v| v as f32).collect::<Vec<_>>())
        .collect();
    set(FieldName::FingertipPosition, &tips);
    set(FieldName::PreviousAction, &s.action);
    row
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn rotate(sym: &Symmetry, r: Rotation, row: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0; row.len()];
    sym.apply_obs(r, row, &mut out);
    out
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn three_steps_of_minus_120_are_the_identity(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            let mut x = row.clone();
            for _ in 0..3 {
                x = rotate(&sym, Rotation::MINUS_120, &x);
            }
            prop_assert!(max_diff(&x, &row) < 1e-5, "{}", layout.name());
            // The quaternion comes back with its own sign, not negated.
            let q = layout.range(FieldName::ObjectOrientation);
            prop_assert!(max_diff(&x[q.clone()], &row[q]) < 1e-5);
        }
    }

    #[test]
    fn minus_120_then_minus_240_is_the_identity(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            let x = rotate(&sym, Rotation::MINUS_240, &rotate(&sym, Rotation::MINUS_120, &row));
            prop_assert!(max_diff(&x, &row) < 1e-5, "{}", layout.name());
            let y = rotate(&sym, Rotation::MINUS_120, &rotate(&sym, Rotation::MINUS_240, &row));
            prop_assert!(max_diff(&y, &row) < 1e-5);
        }
    }

    #[test]
    fn the_reward_is_invariant(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            let (ag, dg) = (layout.range(FieldName::AchievedGoal), layout.range(FieldName::DesiredGoal));
            let r0 = reward(&row[ag.clone()], &row[dg.clone()]);
            for r in [Rotation::MINUS_120, Rotation::MINUS_240] {
                let x = rotate(&sym, r, &row);
                prop_assert!((reward(&x[ag.clone()], &x[dg.clone()]) - r0).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn forward_kinematics_is_equivariant(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            for r in [Rotation::MINUS_120, Rotation::MINUS_240] {
                let x = rotate(&sym, r, &row);
                let tips = fingertip_positions(&x[layout.range(FieldName::JointPosition)]);
                let stored = &x[layout.range(FieldName::FingertipPosition)];
                for (f, tip) in tips.iter().enumerate() {
                    for axis in 0..3 {
                        prop_assert!((tip[axis] as f32 - stored[3 * f + axis]).abs() < 1e-6);
                    }
                }
            }
        }
    }

    #[test]
    fn keypoints_stay_consistent_with_the_pose(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            for r in [Rotation::MINUS_120, Rotation::MINUS_240] {
                let x = rotate(&sym, r, &row);
                let kp = keypoints_from_pose(
                    &x[layout.range(FieldName::ObjectPosition)],
                    &x[layout.range(FieldName::ObjectOrientation)],
                );
                prop_assert!(max_diff(&kp, &x[layout.range(FieldName::ObjectKeypoints)]) < 1e-5);
                // The rotated quaternion is the rotation composed with the original.
                let expected = nalgebra::UnitQuaternion::from_axis_angle(
                    &nalgebra::Vector3::z_axis(), r.angle_rad(),
                ) * unit_quaternion(&row[layout.range(FieldName::ObjectOrientation)]);
                let got = unit_quaternion(&x[layout.range(FieldName::ObjectOrientation)]);
                prop_assert!(expected.angle_to(&got) < 1e-4);
            }
        }
    }

    #[test]
    fn the_action_is_permuted_like_the_previous_action(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            for r in Rotation::ALL {
                let x = rotate(&sym, r, &row);
                let mut action = [0.0f32; 9];
                sym.apply_action(r, &s.action, &mut action);
                prop_assert_eq!(&x[layout.range(FieldName::PreviousAction)], &action[..]);
            }
        }
    }

    #[test]
    fn in_place_equals_out_of_place(s in scene()) {
        for layout in Layout::all() {
            let sym = Symmetry::new(&layout);
            let row = observation(&layout, &s);
            let mut in_place = row.clone();
            sym.apply_obs_in_place(Rotation::MINUS_240, &mut in_place);
            prop_assert_eq!(in_place, rotate(&sym, Rotation::MINUS_240, &row));
        }
    }
}

#[test]
fn the_documented_permutation() {
    // theta = -120: new[f0] = old[f240], new[f120] = old[f0], new[f240] = old[f120].
    let old: Vec<f32> = (0..9).map(|v| v as f32).collect();
    let mut new = [0.0f32; 9];
    rotate_action(Rotation::MINUS_120, &old, &mut new);
    assert_eq!(new, [6.0, 7.0, 8.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    // theta = -240: new[f0] = old[f120], new[f120] = old[f240], new[f240] = old[f0].
    rotate_action(Rotation::MINUS_240, &old, &mut new);
    assert_eq!(new, [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 0.0, 1.0, 2.0]);
}

#[test]
fn rotations_form_a_group() {
    for a in Rotation::ALL {
        assert_eq!(a.compose(a.inverse()), Rotation::IDENTITY);
        for b in Rotation::ALL {
            assert_eq!(a.compose(b), b.compose(a));
        }
    }
    assert_eq!(Rotation::new(-1), Rotation::MINUS_240);
    assert_eq!(Rotation::MINUS_120.label(), "-120");
}

#[test]
fn a_point_on_finger_0_axis_moves_to_finger_120() {
    // Finger 0 lies along +y; -120 degrees carries +y to the direction of finger 120.
    let layout = Layout::new(Task::Push, crate::dataset::LayoutKind::V1);
    let sym = Symmetry::new(&layout);
    let mut row = vec![0.0f32; layout.obs_dim()];
    let p = layout.range(FieldName::ObjectPosition);
    row[p.start + 1] = 1.0;
    let x = rotate(&sym, Rotation::MINUS_120, &row);
    let yaw = crate::trifinger::kinematics::finger_yaw_rad(1);
    assert!((x[p.start] - (-(yaw.sin()) as f32)).abs() < 1e-6);
    assert!((x[p.start + 1] - yaw.cos() as f32).abs() < 1e-6);
}
