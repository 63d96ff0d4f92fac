//! Headless renderer against a committed golden PNG, and MPC-overlay pixels against the camera
//! projection. Runs on lavapipe (software Vulkan) with no display; skips with a message when no
//! wgpu adapter exists, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI) makes that a failure.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use mpcrl_app::render::{OrbitCamera, Pose, RenderScene, Renderer, Rgba, Shape};

fn renderer_or_skip() -> Option<Renderer> {
    match Renderer::headless() {
        Ok(r) => Some(r),
        Err(e) if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1") => {
            eprintln!("skipping: {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// The fixed scene: one of each primitive on the ground grid, an arrow and a polyline.
fn fixed_scene() -> RenderScene {
    let mut scene = RenderScene {
        camera: OrbitCamera {
            target_m: Vec3::new(0.0, 0.0, 0.4),
            yaw_rad: -2.3,
            pitch_rad: 0.45,
            distance_m: 4.0,
            ..OrbitCamera::default()
        },
        ..RenderScene::default()
    };
    scene.push_shape(
        Shape::Box {
            half_extents_m: Vec3::new(0.3, 0.2, 0.25),
        },
        Pose {
            translation_m: Vec3::new(-0.8, 0.0, 0.25),
            rotation: Quat::from_rotation_z(0.4),
        },
        Rgba::from_srgb8(200, 80, 60),
    );
    scene.push_shape(
        Shape::Sphere { radius_m: 0.3 },
        Pose::from_translation(Vec3::new(0.2, -0.6, 0.3)),
        Rgba::from_srgb8(70, 150, 220),
    );
    scene.push_shape(
        Shape::Capsule {
            radius_m: 0.12,
            half_height_m: 0.3,
        },
        Pose {
            translation_m: Vec3::new(0.6, 0.5, 0.5),
            rotation: Quat::from_rotation_x(0.5),
        },
        Rgba::from_srgb8(90, 190, 110),
    );
    scene.push_shape(
        Shape::Cylinder {
            radius_m: 0.2,
            half_height_m: 0.15,
        },
        Pose::from_translation(Vec3::new(-0.2, 0.9, 0.15)),
        Rgba::from_srgb8(220, 190, 70),
    );
    scene.push_arrow(
        Vec3::new(-0.8, 0.0, 0.5),
        Vec3::new(-0.8, 0.0, 1.2),
        Rgba::from_srgb8(255, 255, 255),
    );
    let path: Vec<Vec3> = (0..12)
        .map(|i| {
            Vec3::new(
                -1.0 + 0.2 * i as f32,
                -1.2 + 0.05 * (i * i) as f32 * 0.1,
                0.02,
            )
        })
        .collect();
    scene.push_polyline(&path, Rgba::from_srgb8(255, 0, 255));
    scene
}

fn golden_path(name: &str) -> PathBuf {
    manifest_dir().join("tests/golden").join(name)
}

/// Pixels whose largest channel difference exceeds this count as different.
const CHANNEL_TOLERANCE: u8 = 12;
/// At most this fraction of pixels may differ (covers Vulkan vs GL and driver rounding; the two
/// software backends differ in about 1 pixel of 640×480 per shared/spec/ecosystem.md Q2).
const MAX_DIFFERENT_FRACTION: f64 = 0.002;

#[test]
fn fixed_scene_matches_golden_png() {
    let Some(mut renderer) = renderer_or_skip() else {
        return;
    };
    let (w, h) = (320, 240);
    let image = renderer
        .render_to_image(&fixed_scene(), w, h)
        .expect("render");
    let path = golden_path("fixed_scene.png");
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    image
        .save(out_dir.join("fixed_scene.actual.png"))
        .expect("save actual");
    if std::env::var("UPDATE_GOLDEN").as_deref() == Ok("1") {
        image.save(&path).expect("write golden");
    }
    let golden = image::open(&path)
        .expect("golden PNG present (UPDATE_GOLDEN=1 writes it)")
        .to_rgba8();
    assert_eq!(golden.dimensions(), (w, h));
    let different = image
        .pixels()
        .zip(golden.pixels())
        .filter(|(a, b)| {
            a.0.iter()
                .zip(b.0.iter())
                .any(|(x, y)| x.abs_diff(*y) > CHANNEL_TOLERANCE)
        })
        .count();
    let fraction = different as f64 / f64::from(w * h);
    assert!(
        fraction <= MAX_DIFFERENT_FRACTION,
        "{different} pixels ({:.3} %) differ from {} by more than {CHANNEL_TOLERANCE}; actual saved in {}",
        fraction * 100.0,
        path.display(),
        out_dir.display()
    );
}

/// Independent of the golden: the background shows the clear colour exactly, and each shape's
/// centre pixel has the hue of its colour (its largest channel is the colour's largest).
#[test]
fn fixed_scene_pixels_have_the_expected_colours() {
    let Some(mut renderer) = renderer_or_skip() else {
        return;
    };
    let (w, h) = (320, 240);
    let scene = fixed_scene();
    let image = renderer.render_to_image(&scene, w, h).expect("render");
    // Top-left corner is sky (above the horizon at this pitch).
    let bg = scene.background.to_srgb8();
    let corner = image.get_pixel(0, 0).0;
    assert_eq!([corner[0], corner[1], corner[2]], bg);
    for inst in &scene.shapes {
        let p = scene
            .camera
            .project_to_pixel(inst.world_from_shape.translation_m, w, h)
            .expect("visible");
        let px = image.get_pixel(p.x as u32, p.y as u32).0;
        let argmax = |c: [u8; 3]| (0..3).max_by_key(|&i| c[i]).unwrap_or(0);
        assert_eq!(
            argmax([px[0], px[1], px[2]]),
            argmax(inst.color.to_srgb8()),
            "{:?} at {p}: {px:?}",
            inst.shape
        );
    }
}

/// An MPC plan (five points, a CoM path) drawn as small line crosses in unique colours: each
/// colour appears within 2 px of where the camera projects its point, and nowhere else.
#[test]
fn plan_overlay_pixels_appear_where_the_plan_projects() {
    let Some(mut renderer) = renderer_or_skip() else {
        return;
    };
    let (w, h) = (400, 300);
    let mut scene = RenderScene {
        camera: OrbitCamera {
            target_m: Vec3::new(0.0, 0.0, 0.5),
            yaw_rad: 0.7,
            pitch_rad: 0.3,
            ..OrbitCamera::default()
        },
        ..RenderScene::default()
    };
    scene.push_shape(
        Shape::Capsule {
            radius_m: 0.15,
            half_height_m: 0.3,
        },
        Pose::from_translation(Vec3::new(0.0, 0.0, 0.5)),
        Rgba::from_srgb8(150, 150, 160),
    );
    let plan: Vec<Vec3> = (0..5)
        .map(|k| Vec3::new(0.25 * k as f32 - 0.5, 0.8 - 0.2 * k as f32, 0.9))
        .collect();
    let colours: Vec<[u8; 3]> = vec![
        [255, 0, 0],
        [0, 255, 0],
        [0, 0, 255],
        [255, 255, 0],
        [0, 255, 255],
    ];
    for (p, c) in plan.iter().zip(&colours) {
        let color = Rgba::from_srgb8(c[0], c[1], c[2]);
        let d = 0.03;
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            scene.push_line(*p - axis * d, *p + axis * d, color);
        }
    }
    let image = renderer.render_to_image(&scene, w, h).expect("render");
    for (p, c) in plan.iter().zip(&colours) {
        let expected = scene
            .camera
            .project_to_pixel(*p, w, h)
            .expect("plan point in view");
        let hits: Vec<(u32, u32)> = image
            .enumerate_pixels()
            .filter(|(_, _, px)| px.0.iter().zip(c.iter()).all(|(a, b)| a.abs_diff(*b) <= 2))
            .map(|(x, y, _)| (x, y))
            .collect();
        assert!(
            !hits.is_empty(),
            "colour {c:?} for plan point {p} not drawn (expected near {expected})"
        );
        let mean = hits.iter().fold(glam::Vec2::ZERO, |acc, &(x, y)| {
            acc + glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5)
        }) / hits.len() as f32;
        assert!(
            (mean - expected).length() <= 2.0,
            "colour {c:?}: centroid {mean} vs projection {expected}"
        );
        for &(x, y) in &hits {
            let d = (glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - expected).length();
            assert!(
                d <= 12.0,
                "colour {c:?} at ({x}, {y}) is {d} px from its plan point"
            );
        }
    }
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
