//! `sift figure`: figures for the documents, generated from data (SVG, no dependencies).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Args, Subcommand};

use sift::dataset::{Dataset, FieldName};
use sift::formats;
use sift::symmetry::{Rotation, Symmetry};
use sift::trifinger::ARENA_RADIUS_M;
use sift::trifinger::kinematics::{BASE_HEIGHT_M, UPPER_OFFSET_M, world_from_finger};

/// The figures.
#[derive(Debug, Subcommand)]
pub enum FigureCommand {
    /// One episode and its -120 and -240 degree copies seen from above.
    Symmetry(SymmetryArgs),
}

/// Arguments of `sift figure symmetry`.
#[derive(Debug, Args)]
pub struct SymmetryArgs {
    #[command(flatten)]
    data: super::common::DatasetArgs,
    /// The episode to draw.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Output SVG file.
    #[arg(long)]
    out: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
}

const COLOURS: [&str; 3] = ["#1f77b4", "#d62728", "#2ca02c"];
const LIGHT_COLOURS: [&str; 3] = ["#9ecae1", "#f4a6a6", "#a8dba8"];
const SIZE_PX: f64 = 640.0;
const VIEW_M: f64 = 0.23;

fn px(x: f64, y: f64) -> (f64, f64) {
    let scale = SIZE_PX / (2.0 * VIEW_M);
    (SIZE_PX / 2.0 + x * scale, SIZE_PX / 2.0 - y * scale)
}

fn polyline(svg: &mut String, points: &[(f64, f64)], colour: &str, width: f64, dash: &str) {
    let mut d = String::new();
    for (x, y) in points {
        let (u, v) = px(*x, *y);
        let _ = write!(d, "{u:.1},{v:.1} ");
    }
    let _ = writeln!(
        svg,
        r#"<polyline points="{d}" fill="none" stroke="{colour}" stroke-width="{width}" stroke-dasharray="{dash}" stroke-linejoin="round"/>"#
    );
}

/// The SVG of one episode's cube and fingertip paths in each copy.
fn symmetry_svg(ds: &Dataset, episode: usize) -> String {
    let layout = ds.layout();
    let symmetry = Symmetry::new(layout);
    let ep = ds.episodes()[episode];
    let op = layout.range(FieldName::ObjectPosition);
    let dg = layout.range(FieldName::DesiredGoal);
    let tp = layout.range(FieldName::FingertipPosition);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{s}" height="{h}" viewBox="0 0 {s} {h}" font-family="sans-serif" font-size="13">"#,
        s = SIZE_PX,
        h = SIZE_PX + 76.0
    );
    let _ = writeln!(
        svg,
        r##"<rect width="100%" height="100%" fill="#ffffff"/>"##
    );
    let (cx, cy) = px(0.0, 0.0);
    let r = ARENA_RADIUS_M * (SIZE_PX / (2.0 * VIEW_M)) as f32;
    let _ = writeln!(
        svg,
        r##"<circle cx="{cx}" cy="{cy}" r="{r}" fill="#f6f6f6" stroke="#555" stroke-width="2"/>"##
    );
    // Finger bases (the upper joint seen from above) and their names.
    for (f, name) in ["finger 0", "finger 120", "finger 240"].iter().enumerate() {
        let base = world_from_finger(f)
            * nalgebra::Vector3::new(UPPER_OFFSET_M[0], UPPER_OFFSET_M[1] * 3.0, BASE_HEIGHT_M);
        let (u, v) = px(base.x, base.y);
        let _ = writeln!(
            svg,
            r##"<text x="{u:.1}" y="{v:.1}" text-anchor="middle" fill="#333">{name}</text>"##
        );
    }
    let mut row = vec![0.0f32; ds.obs_dim()];
    for (c, rotation) in Rotation::ALL.iter().enumerate() {
        let mut cube = Vec::with_capacity(ep.len);
        let mut tips: [Vec<(f64, f64)>; 3] = Default::default();
        for r in ep.rows() {
            symmetry.apply_obs(*rotation, ds.obs_row(r), &mut row);
            cube.push((f64::from(row[op.start]), f64::from(row[op.start + 1])));
            for (f, t) in tips.iter_mut().enumerate() {
                t.push((
                    f64::from(row[tp.start + 3 * f]),
                    f64::from(row[tp.start + 3 * f + 1]),
                ));
            }
        }
        for t in &tips {
            polyline(&mut svg, t, LIGHT_COLOURS[c], 1.0, "3,2");
        }
        polyline(&mut svg, &cube, COLOURS[c], 3.0, "none");
        let (u, v) = px(cube[0].0, cube[0].1);
        let _ = writeln!(
            svg,
            r#"<circle cx="{u:.1}" cy="{v:.1}" r="5" fill="{}"/>"#,
            COLOURS[c]
        );
        symmetry.apply_obs(*rotation, ds.obs_row(ep.last()), &mut row);
        let (u, v) = px(f64::from(row[dg.start]), f64::from(row[dg.start + 1]));
        let _ = writeln!(
            svg,
            r#"<path d="M{a:.1},{b:.1} L{c2:.1},{d:.1} M{a:.1},{d:.1} L{c2:.1},{b:.1}" stroke="{col}" stroke-width="3"/>"#,
            a = u - 7.0,
            b = v - 7.0,
            c2 = u + 7.0,
            d = v + 7.0,
            col = COLOURS[c]
        );
        let _ = writeln!(
            svg,
            r#"<rect x="{x}" y="{y}" width="14" height="14" fill="{}"/><text x="{tx}" y="{ty}">{} copy</text>"#,
            COLOURS[c],
            rotation.label(),
            x = 20.0 + 200.0 * c as f64,
            y = SIZE_PX + 10.0,
            tx = 40.0 + 200.0 * c as f64,
            ty = SIZE_PX + 22.0
        );
    }
    let _ = writeln!(
        svg,
        r##"<text x="20" y="{y}" fill="#333">Episode {episode} of {}, from above. Thick: cube path (dot = start, x = goal).</text>"##,
        ds.origin().path.display(),
        y = SIZE_PX + 44.0
    );
    let _ = writeln!(
        svg,
        r##"<text x="20" y="{y}" fill="#333">Dashed: fingertip paths. Each copy is the raw episode rotated about the arena centre.</text>"##,
        y = SIZE_PX + 62.0
    );
    svg.push_str("</svg>\n");
    svg
}

/// Runs `sift figure`.
pub fn run(cmd: &FigureCommand) -> Result<ExitCode> {
    match cmd {
        FigureCommand::Symmetry(args) => {
            let ds = args.data.load()?;
            if args.episode >= ds.n_episodes() {
                bail!(
                    "episode {} is past the dataset's {} episodes",
                    args.episode,
                    ds.n_episodes()
                );
            }
            formats::write_text(
                &args.out,
                &symmetry_svg(&ds, args.episode),
                super::common::overwrite(args.force),
            )?;
            eprintln!("wrote {}", args.out.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
