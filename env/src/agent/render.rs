//! `rgb_array` frames drawn with tiny-skia: the road and its lanes, both vehicles, the paper's safety
//! ellipse around the TV, the EV's latest prediction of the TV, and an optional head-up display of text
//! lines (rasterised with ab_glyph from the embedded DejaVu Sans). The camera follows the EV.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform};

use crate::simulation::{Role, Simulation};

/// Smallest frame side drawn, pixels: a smaller request is drawn at this size (callers that take sizes
/// from users refuse smaller ones instead).
pub const MIN_RENDER_SIDE: u32 = 16;

/// Largest frame side callers that take sizes from users accept, pixels (bounded memory: an 8192 x 8192
/// frame is 200 MB).
pub const MAX_RENDER_SIDE: u32 = 8192;

/// `(width, height)` of a frame unless configured otherwise, pixels: a wide strip of road.
pub const DEFAULT_RENDER_SIZE: (u32, u32) = (640, 200);

/// Metres of road shown ahead of and behind the EV.
const VIEW_AHEAD_M: f64 = 55.0;
const VIEW_BEHIND_M: f64 = 25.0;

fn paint(r: u8, g: u8, b: u8, a: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(r, g, b, a));
    p.anti_alias = true;
    p
}

/// An RGB frame (`height x width x 3`, row-major) of the simulation's current state, with `hud` drawn as
/// text lines in the top-left corner (none: no display).
pub fn render_rgb(
    sim: &Simulation,
    tv_prediction: Option<&[[f64; 2]]>,
    width: u32,
    height: u32,
    hud: &[String],
) -> Vec<u8> {
    let (width, height) = (width.max(MIN_RENDER_SIDE), height.max(MIN_RENDER_SIDE));
    let mut pixmap = Pixmap::new(width, height).expect("non-zero size");
    pixmap.fill(Color::from_rgba8(70, 140, 70, 255));
    let road = sim.config().road;
    let ev = sim.state(Role::Ev);
    let x0 = ev.x - VIEW_BEHIND_M;
    let scale = width as f64 / (VIEW_AHEAD_M + VIEW_BEHIND_M);
    let margin = (height as f64 - road.width() * scale).max(0.0) / 2.0;
    // World (x right, y up) to pixels (y down).
    let to_px = |x: f64, y: f64| (((x - x0) * scale) as f32, (height as f64 - margin - y * scale) as f32);

    let (_, top) = to_px(x0, road.width());
    let (_, bottom) = to_px(x0, 0.0);
    if let Some(r) = Rect::from_ltrb(0.0, top, width as f32, bottom) {
        pixmap.fill_rect(r, &paint(60, 60, 65, 255), Transform::identity(), None);
    }
    for lane in 0..=road.lane_count {
        let (_, y) = to_px(x0, lane as f64 * road.lane_width);
        let mut pb = PathBuilder::new();
        pb.move_to(0.0, y);
        pb.line_to(width as f32, y);
        let Some(line) = pb.finish() else { continue };
        let edge = lane == 0 || lane == road.lane_count;
        let dash = if edge {
            None
        } else {
            StrokeDash::new(vec![3.0 * scale as f32, 3.0 * scale as f32], (-x0 * scale) as f32 % (6.0 * scale as f32))
        };
        let stroke = Stroke { width: if edge { 2.0 } else { 1.5 }, dash, ..Stroke::default() };
        pixmap.stroke_path(&line, &paint(240, 240, 240, 255), &stroke, Transform::identity(), None);
    }

    let tv = sim.state(Role::Tv);
    let ellipse = sim.config().ev_mpc.safety.ellipse;
    let (cx, cy) = to_px(tv.x, tv.y);
    let (ax, ay) = ((ellipse.semi_axis_x * scale) as f32, (ellipse.semi_axis_y * scale) as f32);
    if let Some(oval) = Rect::from_ltrb(cx - ax, cy - ay, cx + ax, cy + ay).and_then(PathBuilder::from_oval) {
        pixmap.stroke_path(
            &oval,
            &paint(255, 200, 0, 220),
            &Stroke { width: 1.5, ..Stroke::default() },
            Transform::identity(),
            None,
        );
    }
    if let Some(points) = tv_prediction {
        let mut pb = PathBuilder::new();
        for p in points {
            let (px, py) = to_px(p[0], p[1]);
            pb.push_circle(px, py, 2.0);
        }
        if let Some(dots) = pb.finish() {
            pixmap.fill_path(&dots, &paint(230, 230, 230, 255), FillRule::Winding, Transform::identity(), None);
        }
    }
    let footprint = sim.config().footprint;
    for (state, colour) in [(ev, paint(40, 90, 230, 255)), (tv, paint(220, 45, 45, 255))] {
        let mut pb = PathBuilder::new();
        for (i, c) in footprint.corners(&state).iter().enumerate() {
            let (px, py) = to_px(c[0], c[1]);
            if i == 0 {
                pb.move_to(px, py)
            } else {
                pb.line_to(px, py)
            }
        }
        pb.close();
        if let Some(body) = pb.finish() {
            pixmap.fill_path(&body, &colour, FillRule::Winding, Transform::identity(), None);
        }
    }
    draw_hud(&mut pixmap, hud);
    // Opaque background, so the premultiplied RGBA bytes are plain RGB plus alpha.
    pixmap.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
}

/// HUD text height, as a fraction of the frame's height (at least 9 pixels).
const HUD_LINE_FRACTION: f32 = 0.07;

/// White text lines on a translucent dark box in the top-left corner.
fn draw_hud(pixmap: &mut Pixmap, lines: &[String]) {
    if lines.is_empty() {
        return;
    }
    let font = FontRef::try_from_slice(dejavu::sans::regular()).expect("the embedded DejaVu Sans is a valid font");
    let size = (pixmap.height() as f32 * HUD_LINE_FRACTION).max(9.0);
    let scaled = font.as_scaled(PxScale::from(size));
    let line_height = scaled.height() + scaled.line_gap();
    let pad = (0.3 * size).round();
    let text_width = |line: &str| line.chars().map(|c| scaled.h_advance(font.glyph_id(c))).sum::<f32>();
    let box_width = lines.iter().map(|l| text_width(l)).fold(0.0, f32::max) + 2.0 * pad;
    let box_height = line_height * lines.len() as f32 + 2.0 * pad;
    if let Some(r) =
        Rect::from_xywh(0.0, 0.0, box_width.min(pixmap.width() as f32), box_height.min(pixmap.height() as f32))
    {
        pixmap.fill_rect(r, &paint(0, 0, 0, 150), Transform::identity(), None);
    }
    let (width, height) = (pixmap.width() as i32, pixmap.height() as i32);
    let pixels = pixmap.pixels_mut();
    for (i, line) in lines.iter().enumerate() {
        let baseline = pad + scaled.ascent() + i as f32 * line_height;
        let mut x = pad;
        for c in line.chars() {
            let id = font.glyph_id(c);
            let glyph = id.with_scale_and_position(PxScale::from(size), ab_glyph::point(x, baseline));
            x += scaled.h_advance(id);
            let Some(outline) = font.outline_glyph(glyph) else { continue };
            let bounds = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let (px, py) = (bounds.min.x as i32 + gx as i32, bounds.min.y as i32 + gy as i32);
                if (0..width).contains(&px) && (0..height).contains(&py) {
                    let pixel = &mut pixels[(py * width + px) as usize];
                    // Blend towards white by the glyph's coverage (the frame is opaque).
                    let mix = |v: u8| (v as f32 + (255.0 - v as f32) * coverage.clamp(0.0, 1.0)).round() as u8;
                    *pixel = tiny_skia::PremultipliedColorU8::from_rgba(
                        mix(pixel.red()),
                        mix(pixel.green()),
                        mix(pixel.blue()),
                        255,
                    )
                    .expect("opaque colours are valid premultiplied colours");
                }
            });
        }
    }
}
