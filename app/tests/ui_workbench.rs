//! egui_kittest tests driving the real workbench panels on CPU (no display): the parameter
//! slider edits the session and logs an event, pause/step advance exactly one control step,
//! the inspector lists the selected env's landmarks, and a full render (viewport included)
//! is saved as an artefact.

use eframe::egui;
use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use mpcrl_app::gui::WorkbenchApp;
use mpcrl_app::session::{EventKind, ParamClass};

fn harness(num_envs: u32, viewport: bool) -> Harness<'static, WorkbenchApp> {
    let mut app = WorkbenchApp::inline("stand", num_envs, 3).expect("stand task");
    app.show_viewport = viewport;
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .build_ui_state(|ui, app: &mut WorkbenchApp| app.show(ui, None), app)
}

fn steps(h: &Harness<'_, WorkbenchApp>) -> u64 {
    h.state()
        .link
        .inline()
        .expect("inline session")
        .step_count()
}

#[test]
fn reward_weight_slider_changes_the_session_weight_and_records_an_edit() {
    let mut h = harness(4, false);
    h.run_steps(2);
    let session = h.state().link.inline().expect("inline");
    assert_eq!(session.param("rewards.upright.weight"), Some(1.0));
    h.get_by_role_and_label(Role::Slider, "rewards.upright.weight")
        .set_value_accesskit(2.5);
    h.run_steps(3);
    let session = h.state().link.inline().expect("inline");
    assert_eq!(session.param("rewards.upright.weight"), Some(2.5));
    assert_eq!(
        h.state().frame.term_weights[0],
        2.5,
        "the next frame carries the new weight"
    );
    let edits: Vec<_> = session
        .events()
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::ParamEdit {
                path,
                old,
                new,
                class,
            } => Some((path.clone(), *old, *new, *class)),
            _ => None,
        })
        .collect();
    assert_eq!(
        edits,
        vec![(
            "rewards.upright.weight".to_owned(),
            1.0,
            2.5,
            ParamClass::Live
        )]
    );
    // The editor shows the edit in its event list and the badge for the class.
    h.get_by_label_contains("rewards.upright.weight 1 -> 2.5");
    assert!(!h.get_all_by_label("LIVE").collect::<Vec<_>>().is_empty());
    assert!(!h.get_all_by_label("RESTART").collect::<Vec<_>>().is_empty());
}

#[test]
fn pause_and_step_advance_exactly_one_control_step() {
    let mut h = harness(2, false);
    h.run_steps(3);
    assert_eq!(steps(&h), 0, "starts paused");
    h.get_by_label("Step").click();
    h.run_steps(4);
    assert_eq!(steps(&h), 1, "one click, one step");
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(4);
    assert_eq!(steps(&h), 2, "→ steps once");
    h.get_by_label("step 2  t = 0.04 s");
    // Space runs (the inline session steps once per UI frame) and pauses again.
    h.key_press(egui::Key::Space);
    h.run_steps(5);
    let running = steps(&h);
    assert!(running >= 5, "running: {running} steps");
    h.key_press(egui::Key::Space);
    h.run_steps(1);
    let paused_at = steps(&h);
    h.run_steps(5);
    assert_eq!(steps(&h), paused_at, "paused again");
    assert!(h.state().frame.paused);
}

#[test]
fn inspector_lists_the_selected_envs_landmarks() {
    let mut h = harness(4, false);
    h.run_steps(2);
    h.get_by_label("env 0 of 4");
    for l in ["L0", "L1", "L2"] {
        h.get_by_label(l);
    }
    // Tab selects the next env; the table shows that env's plan values.
    h.key_press(egui::Key::Tab);
    h.run_steps(3);
    h.get_by_label("env 1 of 4");
    let frame = h.state().frame.clone();
    assert_eq!(frame.selected_env, 1);
    for l in &frame.plan.landmarks {
        h.get_by_label(&format!("{:.4}", l.error_m));
        h.get_by_label(&format!("{:.3}", l.reward));
    }
    // The per-env table can sort worst first.
    h.get_by_label("worst first").click();
    h.run_steps(2);
    let worst = (0..4)
        .min_by(|&a, &b| {
            let mean = |e: u32| frame.env_landmark_rewards(e).iter().sum::<f32>();
            mean(a).total_cmp(&mean(b))
        })
        .expect("envs");
    let rows: Vec<String> = h
        .get_all_by_label_contains("mean landmark reward")
        .filter_map(|n| n.accesskit_node().label())
        .collect();
    assert!(
        rows.first()
            .is_some_and(|r| r.starts_with(&format!("env {worst:>3}"))),
        "{rows:?}"
    );
}

#[test]
fn help_overlay_lists_every_command_shortcut() {
    let mut h = harness(1, false);
    h.run_steps(1);
    assert!(
        h.query_by_label("Shift+Tab").is_none(),
        "help is closed at start"
    );
    h.key_press(egui::Key::F1);
    h.run_steps(2);
    for c in mpcrl_app::gui::Command::ALL {
        assert!(
            h.query_all_by_label(c.label()).next().is_some(),
            "help lists {c:?}"
        );
        assert!(
            h.query_all_by_label(&c.shortcut_text()).next().is_some(),
            "help shows the shortcut of {c:?}"
        );
    }
}

#[test]
fn workbench_renders_with_the_viewport() {
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut WorkbenchApp| app.show(ui, None),
            WorkbenchApp::inline("stand", 4, 3).expect("stand"),
        );
    h.run_steps(3);
    let image = match h.render() {
        Ok(i) => i,
        Err(e) if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1") => {
            eprintln!("skipping: no wgpu adapter for kittest ({e})");
            return;
        }
        Err(e) => panic!("{e}"),
    };
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ui_workbench.png");
    image.save(&out).expect("save artefact");
    // Paused and the camera still: later UI frames reuse the viewport texture.
    assert!(h.state().viewport.reused_frames >= 1);
    assert!(
        h.state().viewport.adapter().is_some(),
        "viewport drew through the renderer"
    );
    // The centre of the window is the viewport: it shows the scene, not a flat panel colour.
    let (w, h_px) = image.dimensions();
    let mut colours = std::collections::HashSet::new();
    for y in (h_px / 4..h_px / 2).step_by(7) {
        for x in (w * 3 / 8..w * 5 / 8).step_by(7) {
            colours.insert(image.get_pixel(x, y).0);
        }
    }
    assert!(
        colours.len() > 20,
        "viewport region has {} distinct colours; artefact at {}",
        colours.len(),
        out.display()
    );
}
