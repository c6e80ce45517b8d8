//! The 3D view, drawn with egui's painter and nalgebra: the arena, the three fingers from
//! forward kinematics, the cube as a box from its pose, the goal, trajectories, and optionally the
//! -120 / -240 degree rotated copies of the episode in their own colours.

use egui::{Color32, Pos2, Rect, Sense, Shape, Stroke, Ui, pos2};
use nalgebra::Vector3;

use sift::Task;
use sift::dataset::layout::{N_FINGERS, N_KEYPOINTS};
use sift::trifinger::keypoints::{corner_signs, keypoints_from_pose};
use sift::trifinger::kinematics::{FingerChain, world_from_finger};
use sift::trifinger::{ARENA_RADIUS_M, SUCCESS_DISTANCE_M};

use super::panels::{Commands, palette};
use super::state::{AppState, Camera, Command, SceneFields};

/// Height of the arena wall drawn (m).
const WALL_HEIGHT_M: f32 = 0.05;
/// Vertical field of view.
const FOV_Y_RAD: f32 = 0.75;

/// A camera's projection onto a screen rectangle.
struct Projection {
    eye: Vector3<f32>,
    right: Vector3<f32>,
    up: Vector3<f32>,
    forward: Vector3<f32>,
    centre: Pos2,
    focal_px: f32,
}

impl Projection {
    fn new(camera: &Camera, rect: Rect) -> Self {
        let target = Vector3::from(camera.target_m);
        let (sy, cy) = camera.yaw_rad.sin_cos();
        let (sp, cp) = camera.pitch_rad.sin_cos();
        let eye = target + camera.distance_m * Vector3::new(cp * cy, cp * sy, sp);
        let forward = (target - eye).normalize();
        let right = forward.cross(&Vector3::z()).normalize();
        let up = right.cross(&forward);
        Projection {
            eye,
            right,
            up,
            forward,
            centre: rect.center(),
            focal_px: 0.5 * rect.height() / (0.5 * FOV_Y_RAD).tan(),
        }
    }

    /// Screen position of a world point (m), or `None` behind the camera.
    fn project(&self, p: Vector3<f32>) -> Option<Pos2> {
        let d = p - self.eye;
        let z = d.dot(&self.forward);
        if z < 0.01 {
            return None;
        }
        let x = d.dot(&self.right) * self.focal_px / z;
        let y = d.dot(&self.up) * self.focal_px / z;
        Some(pos2(self.centre.x + x, self.centre.y - y))
    }

    fn segment(&self, shapes: &mut Vec<Shape>, a: Vector3<f32>, b: Vector3<f32>, stroke: Stroke) {
        if let (Some(a), Some(b)) = (self.project(a), self.project(b)) {
            shapes.push(Shape::line_segment([a, b], stroke));
        }
    }

    fn polyline(
        &self,
        shapes: &mut Vec<Shape>,
        points: impl Iterator<Item = Vector3<f32>>,
        stroke: Stroke,
    ) {
        let pts: Vec<Pos2> = points.filter_map(|p| self.project(p)).collect();
        if pts.len() >= 2 {
            shapes.push(Shape::line(pts, stroke));
        }
    }
}

fn v3(s: &[f32]) -> Vector3<f32> {
    Vector3::new(s[0], s[1], s[2])
}

fn circle(radius_m: f32, z_m: f32, n: usize) -> impl Iterator<Item = Vector3<f32>> {
    (0..=n).map(move |i| {
        let a = i as f32 / n as f32 * std::f32::consts::TAU;
        Vector3::new(radius_m * a.cos(), radius_m * a.sin(), z_m)
    })
}

/// The 12 edges of a cube given its 8 corners in keypoint order (corners that differ in one
/// sign of [`corner_signs`]).
fn cube_edges() -> impl Iterator<Item = (usize, usize)> {
    (0..N_KEYPOINTS).flat_map(|i| {
        (i + 1..N_KEYPOINTS).filter_map(move |j| {
            let (a, b) = (corner_signs(i), corner_signs(j));
            let differing = (0..3).filter(|&k| a[k] != b[k]).count();
            (differing == 1).then_some((i, j))
        })
    })
}

fn with_alpha(c: Color32, alpha: u8) -> Color32 {
    Color32::from_rgba_unmultiplied(c.r(), c.g(), c.b(), alpha)
}

/// One copy of the focused episode: its observation rows and how to read them.
struct EpisodeRows<'a> {
    rows: &'a [f32],
    obs_dim: usize,
    fields: &'a SceneFields,
    task: Task,
}

/// Draws one copy (raw or rotated) of the focused episode at `step`.
fn draw_copy(
    proj: &Projection,
    shapes: &mut Vec<Shape>,
    episode: &EpisodeRows<'_>,
    step: usize,
    colour: Color32,
    state: &AppState,
) {
    let EpisodeRows {
        rows,
        obs_dim: d,
        fields,
        task,
    } = *episode;
    let n = rows.len() / d;
    if n == 0 {
        return;
    }
    let row = &rows[step.min(n - 1) * d..(step.min(n - 1) + 1) * d];
    if state.scene.show_trails {
        let faint = Stroke::new(1.5, with_alpha(colour, 150));
        proj.polyline(
            shapes,
            rows.chunks_exact(d)
                .map(|r| v3(&r[fields.position.clone()])),
            faint,
        );
        for f in 0..N_FINGERS {
            let o = fields.tips.start + 3 * f;
            proj.polyline(
                shapes,
                rows.chunks_exact(d).map(|r| v3(&r[o..o + 3])),
                Stroke::new(1.0, with_alpha(colour, 70)),
            );
        }
    }
    // The goal: a point with its success radius (push) or a ghost cube (lift).
    let goal = &row[fields.goal.clone()];
    let goal_stroke = Stroke::new(1.5, with_alpha(palette::THETA, 200));
    match task {
        Task::Lift if goal.len() >= 3 * N_KEYPOINTS => {
            for (i, j) in cube_edges() {
                proj.segment(shapes, v3(&goal[3 * i..]), v3(&goal[3 * j..]), goal_stroke);
            }
        }
        _ => {
            let g = v3(goal);
            proj.polyline(
                shapes,
                circle(SUCCESS_DISTANCE_M, 0.0, 24).map(|p| p + g),
                goal_stroke,
            );
            proj.segment(
                shapes,
                g - Vector3::new(0.01, 0.0, 0.0),
                g + Vector3::new(0.01, 0.0, 0.0),
                goal_stroke,
            );
            proj.segment(
                shapes,
                g - Vector3::new(0.0, 0.01, 0.0),
                g + Vector3::new(0.0, 0.01, 0.0),
                goal_stroke,
            );
        }
    }
    // The cube as a box from its pose.
    let kp = keypoints_from_pose(
        &row[fields.position.clone()],
        &row[fields.orientation.clone()],
    );
    let cube = Stroke::new(2.0, colour);
    for (i, j) in cube_edges() {
        proj.segment(shapes, v3(&kp[3 * i..]), v3(&kp[3 * j..]), cube);
    }
    // The fingers from forward kinematics of the joint angles.
    if state.scene.show_fingers {
        let q = &row[fields.joints.clone()];
        for f in 0..N_FINGERS {
            let chain = FingerChain::new([
                f64::from(q[3 * f]),
                f64::from(q[3 * f + 1]),
                f64::from(q[3 * f + 2]),
            ]);
            let world = world_from_finger(f);
            let pts: Vec<Vector3<f32>> = [chain.base, chain.middle, chain.lower, chain.tip]
                .iter()
                .map(|p| (world * p).cast::<f32>())
                .collect();
            let link = Stroke::new(4.0, with_alpha(colour, 220));
            proj.segment(
                shapes,
                pts[0] + Vector3::new(0.0, 0.0, 0.04),
                pts[0],
                Stroke::new(6.0, with_alpha(colour, 120)),
            );
            for w in pts.windows(2) {
                proj.segment(shapes, w[0], w[1], link);
            }
            if let Some(tip) = proj.project(pts[3]) {
                shapes.push(Shape::circle_filled(tip, 4.0, colour));
            }
        }
    }
}

/// The 3D view of the focused episode.
pub fn scene_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    ui.horizontal(|ui| {
        let mut scene = state.scene;
        ui.label(egui::RichText::new("raw").color(palette::RAW));
        ui.checkbox(
            &mut scene.show_rotated[0],
            egui::RichText::new("-120°").color(palette::MINUS_120),
        );
        ui.checkbox(
            &mut scene.show_rotated[1],
            egui::RichText::new("-240°").color(palette::MINUS_240),
        );
        ui.checkbox(&mut scene.show_trails, "trails");
        ui.checkbox(&mut scene.show_fingers, "fingers");
        if scene != state.scene {
            out.push(Command::EditScene(scene));
        }
        if ui.button("Reset view").clicked() {
            out.push(Command::ResetCamera);
        }
    });
    let size = ui.available_size().max(egui::vec2(100.0, 100.0));
    let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, Color32::from_rgb(18, 20, 24));
    // Camera: drag orbits, right/middle drag pans, scroll zooms, double-click resets.
    let mut camera = state.scene.camera;
    if response.dragged_by(egui::PointerButton::Primary) {
        let delta = response.drag_delta();
        camera.yaw_rad -= delta.x * 0.01;
        camera.pitch_rad = (camera.pitch_rad + delta.y * 0.01).clamp(0.05, 1.5);
    }
    if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
    {
        let delta = response.drag_delta();
        let proj = Projection::new(&camera, rect);
        let scale = camera.distance_m / proj.focal_px;
        let shift = (-delta.x * proj.right + delta.y * proj.up) * scale;
        for (t, s) in camera.target_m.iter_mut().zip(shift.iter()) {
            *t += s;
        }
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            camera.distance_m = (camera.distance_m * (-scroll * 0.002).exp()).clamp(0.15, 3.0);
        }
    }
    if response.double_clicked() {
        out.push(Command::ResetCamera);
    } else if camera != state.scene.camera {
        let mut scene = state.scene;
        scene.camera = camera;
        out.push(Command::EditScene(scene));
    }
    let proj = Projection::new(&camera, rect);
    let mut shapes = Vec::new();
    // Arena floor and wall.
    let floor: Vec<Pos2> = circle(ARENA_RADIUS_M, 0.0, 72)
        .filter_map(|p| proj.project(p))
        .collect();
    if floor.len() > 3 {
        shapes.push(Shape::convex_polygon(
            floor,
            Color32::from_rgb(38, 42, 50),
            Stroke::new(1.0, Color32::from_rgb(90, 96, 110)),
        ));
    }
    let wall = Stroke::new(1.0, Color32::from_rgb(80, 86, 100));
    proj.polyline(&mut shapes, circle(ARENA_RADIUS_M, WALL_HEIGHT_M, 72), wall);
    for p in circle(ARENA_RADIUS_M, 0.0, 24) {
        proj.segment(
            &mut shapes,
            p,
            p + Vector3::new(0.0, 0.0, WALL_HEIGHT_M),
            wall,
        );
    }
    // World axes at the centre.
    let axis = 0.05;
    proj.segment(
        &mut shapes,
        Vector3::zeros(),
        Vector3::new(axis, 0.0, 0.0),
        Stroke::new(1.5, Color32::from_rgb(200, 70, 70)),
    );
    proj.segment(
        &mut shapes,
        Vector3::zeros(),
        Vector3::new(0.0, axis, 0.0),
        Stroke::new(1.5, Color32::from_rgb(70, 200, 70)),
    );
    proj.segment(
        &mut shapes,
        Vector3::zeros(),
        Vector3::new(0.0, 0.0, axis),
        Stroke::new(1.5, Color32::from_rgb(70, 110, 220)),
    );
    let text_colour = ui.visuals().weak_text_color();
    if let (Some(data), Some(e)) = (&state.data, state.playback.episode)
        && state.cache.episode == Some(e)
    {
        let fields = SceneFields::of(&data.ds);
        let d = data.ds.obs_dim();
        let colours = [palette::RAW, palette::MINUS_120, palette::MINUS_240];
        for k in [1, 2] {
            if state.scene.show_rotated[k - 1] {
                draw_copy(
                    &proj,
                    &mut shapes,
                    &EpisodeRows {
                        rows: &state.cache.rows[k],
                        obs_dim: d,
                        fields: &fields,
                        task: data.task(),
                    },
                    state.playback.step,
                    colours[k],
                    state,
                );
            }
        }
        draw_copy(
            &proj,
            &mut shapes,
            &EpisodeRows {
                rows: &state.cache.rows[0],
                obs_dim: d,
                fields: &fields,
                task: data.task(),
            },
            state.playback.step,
            colours[0],
            state,
        );
        painter.extend(shapes);
        painter.text(
            rect.left_top() + egui::vec2(8.0, 6.0),
            egui::Align2::LEFT_TOP,
            format!(
                "episode {}  step {}/{}",
                data.file_index(e),
                state.playback.step,
                data.lens[e].saturating_sub(1)
            ),
            egui::FontId::proportional(13.0),
            Color32::WHITE,
        );
    } else {
        painter.extend(shapes);
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "Focus an episode to see it here",
            egui::FontId::proportional(14.0),
            text_colour,
        );
    }
    painter.text(
        rect.left_bottom() + egui::vec2(8.0, -6.0),
        egui::Align2::LEFT_BOTTOM,
        "drag: orbit · right-drag: pan · scroll: zoom · double-click: reset",
        egui::FontId::proportional(11.0),
        text_colour,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cube_has_twelve_edges_of_one_side_each() {
        let edges: Vec<_> = cube_edges().collect();
        assert_eq!(edges.len(), 12);
        let mut degree = [0; N_KEYPOINTS];
        for (i, j) in edges {
            degree[i] += 1;
            degree[j] += 1;
        }
        assert_eq!(degree, [3; N_KEYPOINTS]);
    }

    #[test]
    fn the_target_projects_to_the_centre() {
        let rect = Rect::from_min_size(pos2(0.0, 0.0), egui::vec2(400.0, 300.0));
        let camera = Camera::default();
        let proj = Projection::new(&camera, rect);
        let p = proj.project(Vector3::from(camera.target_m)).unwrap();
        assert!((p - rect.center()).length() < 1e-3, "{p:?}");
        // Up in the world is up on the screen.
        let above = proj
            .project(Vector3::from(camera.target_m) + Vector3::new(0.0, 0.0, 0.05))
            .unwrap();
        assert!(above.y < p.y);
        // Behind the camera: nothing.
        assert!(proj.project(proj.eye - proj.forward).is_none());
    }
}
