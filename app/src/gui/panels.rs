//! The workbench panels. Each is a value implementing [`View`], so tests can show one alone.

use eframe::egui;
use std::collections::{HashMap, VecDeque};

use egui::{Color32, RichText};
use egui_plot::{Legend, Line, Plot};

use crate::session::{Frame, ParamClass, SessionCommand};

/// A panel: draws itself from the newest frame and queues session commands.
pub trait View {
    /// Panel title.
    fn title(&self) -> &'static str;
    /// Draw the panel.
    fn ui(&mut self, ui: &mut egui::Ui, frame: &Frame, commands: &mut Vec<SessionCommand>);
}

fn badge_color(class: ParamClass) -> Color32 {
    match class {
        ParamClass::Live => Color32::from_rgb(60, 170, 90),
        ParamClass::Rebuild => Color32::from_rgb(210, 150, 40),
        ParamClass::Restart => Color32::from_rgb(210, 70, 60),
    }
}

/// The parameter editor: a slider and a typed field per parameter with its Live / Rebuild /
/// Restart badge. Live edits are sent as they happen; Rebuild and Restart edits wait for
/// "Apply" so dragging does not rebuild the env on every pixel.
#[derive(Debug, Default)]
pub struct ParamsPanel {
    pending: HashMap<String, f64>,
}

impl View for ParamsPanel {
    fn title(&self) -> &'static str {
        "Parameters"
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &Frame, commands: &mut Vec<SessionCommand>) {
        ui.heading(self.title());
        egui::Grid::new("params_grid")
            .num_columns(2)
            .striped(true)
            .show(ui, |ui| {
                for spec in &frame.params {
                    let badge = RichText::new(spec.class.badge())
                        .small()
                        .strong()
                        .color(badge_color(spec.class));
                    ui.label(badge).on_hover_text(spec.class.explanation());
                    let live = spec.class == ParamClass::Live;
                    let mut value = if live {
                        spec.value
                    } else {
                        *self.pending.get(&spec.path).unwrap_or(&spec.value)
                    };
                    let before = value;
                    ui.vertical(|ui| {
                        let unit = if spec.unit.is_empty() {
                            String::new()
                        } else {
                            format!(" [{}]", spec.unit)
                        };
                        let mut slider = egui::Slider::new(&mut value, spec.min..=spec.max)
                            .text(format!("{}{unit}", spec.path));
                        if spec.integer {
                            slider = slider.integer();
                        }
                        ui.add(slider).on_hover_text(&spec.doc);
                        ui.horizontal(|ui| {
                            let speed = if spec.integer {
                                1.0
                            } else {
                                (spec.max - spec.min) / 500.0
                            };
                            ui.add(
                                egui::DragValue::new(&mut value)
                                    .range(spec.min..=spec.max)
                                    .speed(speed),
                            )
                            .on_hover_text(format!("type a value for {}", spec.path));
                            if !live {
                                let changed = (value - spec.value).abs() > 0.0;
                                let apply = ui.add_enabled(
                                    changed,
                                    egui::Button::new(format!(
                                        "Apply ({})",
                                        spec.class.badge().to_lowercase()
                                    )),
                                );
                                if apply.on_hover_text(spec.class.explanation()).clicked() {
                                    commands.push(SessionCommand::EditParam {
                                        path: spec.path.clone(),
                                        value,
                                    });
                                    self.pending.remove(&spec.path);
                                }
                            }
                        });
                    });
                    if spec.integer {
                        value = value.round();
                    }
                    if value != before {
                        if live {
                            commands.push(SessionCommand::EditParam {
                                path: spec.path.clone(),
                                value,
                            });
                        } else {
                            self.pending.insert(spec.path.clone(), value);
                        }
                    }
                    ui.end_row();
                }
            });
        if let Some(err) = &frame.last_error {
            ui.colored_label(Color32::from_rgb(230, 90, 80), err);
        }
        ui.separator();
        ui.label(RichText::new(format!("Events logged: {}", frame.event_count)).small());
        for e in frame.recent_events.iter().rev().take(6) {
            ui.label(
                RichText::new(format!("step {}: {}", e.step, describe_event(&e.kind)))
                    .small()
                    .monospace(),
            );
        }
    }
}

fn describe_event(kind: &crate::session::EventKind) -> String {
    use crate::session::EventKind as K;
    match kind {
        K::ParamEdit {
            path,
            old,
            new,
            class,
        } => format!("{path} {old} -> {new} ({})", class.badge().to_lowercase()),
        K::Reset { seed } => format!("reset (seed {seed})"),
        K::Push { env, impulse_n_s } => format!(
            "push env {env} [{:.0}, {:.0}] N s",
            impulse_n_s[0], impulse_n_s[1]
        ),
        K::CommandVelocity { twist } => format!(
            "command [{:.1}, {:.1}, {:.1}]",
            twist[0], twist[1], twist[2]
        ),
        K::Pause { paused } => {
            if *paused {
                "paused".into()
            } else {
                "resumed".into()
            }
        }
        K::Speed { speed } => format!("speed {speed}x"),
        K::SelectEnv { env } => format!("select env {env}"),
    }
}

/// Samples kept per curve; older ones are dropped and the panel says so.
pub const CURVE_CAPACITY: usize = 2000;

/// Reward curves per term: weighted mean over envs and the selected env, against sim time.
#[derive(Debug, Default)]
pub struct CurvesPanel {
    last_step: Option<u64>,
    mean: Vec<VecDeque<[f64; 2]>>,
    selected: Vec<VecDeque<[f64; 2]>>,
    dropped: bool,
    names: Vec<String>,
    training: Option<std::sync::Arc<crate::session::TrainingView>>,
    /// While training: show the per-step curves instead of the per-iteration ones.
    pub show_steps: bool,
}

impl CurvesPanel {
    /// Take a sample from `frame` if it is a new step.
    pub fn sample(&mut self, frame: &Frame) {
        if frame.training.is_some() {
            self.training.clone_from(&frame.training);
        }
        if self.last_step == Some(frame.step) {
            return;
        }
        self.last_step = Some(frame.step);
        let n_terms = frame.term_names.len();
        if self.names.as_slice() != frame.term_names.as_slice() {
            self.names = frame.term_names.to_vec();
            self.mean = vec![VecDeque::new(); n_terms];
            self.selected = vec![VecDeque::new(); n_terms];
        }
        let t = frame.sim_time_secs;
        for term in 0..n_terms {
            let w = f64::from(frame.term_weights.get(term).copied().unwrap_or(0.0));
            let sum: f64 = (0..frame.num_envs)
                .map(|e| f64::from(frame.env_terms(e).get(term).copied().unwrap_or(0.0)))
                .sum();
            let mean = w * sum / f64::from(frame.num_envs.max(1));
            let sel = w * f64::from(
                frame
                    .env_terms(frame.selected_env)
                    .get(term)
                    .copied()
                    .unwrap_or(0.0),
            );
            for (curves, v) in [(&mut self.mean, mean), (&mut self.selected, sel)] {
                if let Some(c) = curves.get_mut(term) {
                    c.push_back([t, v]);
                    if c.len() > CURVE_CAPACITY {
                        c.pop_front();
                        self.dropped = true;
                    }
                }
            }
        }
    }

    /// Samples held for term `term` (mean over envs).
    pub fn samples(&self, term: usize) -> usize {
        self.mean.get(term).map_or(0, VecDeque::len)
    }

    /// Training iterations plotted (0 when the session does not train).
    pub fn training_points(&self) -> usize {
        self.training.as_ref().map_or(0, |t| t.history.len())
    }

    /// The training curve of one reward term: `(iteration, Episode_Reward/<term>)`.
    pub fn training_curve(&self, term: &str) -> Vec<[f64; 2]> {
        self.training.as_ref().map_or_else(Vec::new, |t| {
            t.history
                .iter()
                .filter_map(|p| {
                    p.terms
                        .iter()
                        .find(|(n, _)| n == term)
                        .map(|(_, v)| [f64::from(p.iteration), *v])
                })
                .collect()
        })
    }

    fn training_ui(&mut self, ui: &mut egui::Ui, t: &crate::session::TrainingView) {
        ui.horizontal(|ui| {
            ui.strong("Training curves");
            ui.label(
                RichText::new(format!(
                    "per reward term: mean weighted episode return per iteration (Episode_Reward/<term>); iteration {}/{}",
                    t.iteration, t.max_iterations
                ))
                .small(),
            );
            ui.selectable_value(&mut self.show_steps, false, "iterations");
            ui.selectable_value(&mut self.show_steps, true, "steps");
        });
        Plot::new("training_curves")
            .legend(Legend::default())
            .height(ui.available_height().max(80.0))
            .show(ui, |plot| {
                for name in &self.names {
                    let pts = self.training_curve(name);
                    if !pts.is_empty() {
                        plot.line(Line::new(name.clone(), pts).width(2.0));
                    }
                }
                let mean: Vec<[f64; 2]> = t
                    .history
                    .iter()
                    .filter_map(|p| p.mean_episode_reward.map(|r| [f64::from(p.iteration), r]))
                    .collect();
                if !mean.is_empty() {
                    plot.line(Line::new("mean episode return", mean).width(1.0));
                }
            });
    }
}

impl View for CurvesPanel {
    fn title(&self) -> &'static str {
        "Reward terms"
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &Frame, _commands: &mut Vec<SessionCommand>) {
        self.sample(frame);
        if let (Some(t), false) = (self.training.clone(), self.show_steps) {
            self.training_ui(ui, &t);
            return;
        }
        ui.horizontal(|ui| {
            if self.training.is_some() {
                ui.selectable_value(&mut self.show_steps, false, "iterations");
                ui.selectable_value(&mut self.show_steps, true, "steps");
            }
            ui.strong(self.title());
            ui.label(
                RichText::new(
                    "weighted value per step: solid = mean over envs, thin = selected env",
                )
                .small(),
            );
            if self.dropped {
                ui.label(
                    RichText::new(format!("(showing the last {CURVE_CAPACITY} samples)"))
                        .small()
                        .italics(),
                );
            }
        });
        Plot::new("reward_curves")
            .legend(Legend::default())
            .height(ui.available_height().max(80.0))
            .show(ui, |plot| {
                for (i, name) in self.names.iter().enumerate() {
                    if let Some(c) = self.mean.get(i) {
                        plot.line(
                            Line::new(
                                format!("{name} (mean)"),
                                c.iter().copied().collect::<Vec<_>>(),
                            )
                            .width(2.0),
                        );
                    }
                    if let Some(c) = self.selected.get(i) {
                        plot.line(
                            Line::new(
                                format!("{name} (env {})", frame.selected_env),
                                c.iter().copied().collect::<Vec<_>>(),
                            )
                            .width(1.0),
                        );
                    }
                }
            });
    }
}

/// How the inspector sorts envs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EnvSort {
    /// By env index.
    #[default]
    ByEnv,
    /// Lowest mean landmark reward first (the envs that need attention).
    WorstFirst,
}

/// The landmark reward inspector: the selected env's landmarks (stage, weight, error, reward),
/// their reward over time, and every env's landmark rewards sortable by env or reward.
#[derive(Debug, Default)]
pub struct InspectorPanel {
    /// Sort order of the env table.
    pub sort: EnvSort,
    history_env: Option<u32>,
    last_step: Option<u64>,
    history: Vec<VecDeque<[f64; 2]>>,
}

impl View for InspectorPanel {
    fn title(&self) -> &'static str {
        "Landmark inspector"
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &Frame, commands: &mut Vec<SessionCommand>) {
        ui.heading(self.title());
        let landmarks = &frame.plan.landmarks;
        if self.history_env != Some(frame.selected_env) || self.history.len() != landmarks.len() {
            // A new env: its history starts now (no mixing of two envs in one curve).
            self.history_env = Some(frame.selected_env);
            self.history = vec![VecDeque::new(); landmarks.len()];
            self.last_step = None;
        }
        if self.last_step != Some(frame.step) {
            self.last_step = Some(frame.step);
            for (h, l) in self.history.iter_mut().zip(landmarks) {
                h.push_back([frame.sim_time_secs, f64::from(l.reward)]);
                if h.len() > CURVE_CAPACITY {
                    h.pop_front();
                }
            }
        }
        ui.label(format!("env {} of {}", frame.selected_env, frame.num_envs));
        if landmarks.is_empty() {
            ui.label("This env has no plan, so no landmarks.");
        } else {
            egui::Grid::new("landmarks_grid")
                .num_columns(5)
                .striped(true)
                .show(ui, |ui| {
                    for h in ["landmark", "stage", "weight", "error [m]", "reward"] {
                        ui.strong(h);
                    }
                    ui.end_row();
                    for (i, l) in landmarks.iter().enumerate() {
                        ui.label(format!("L{i}"));
                        ui.label(l.stage.to_string());
                        ui.label(format!("{:.2}", l.weight));
                        ui.label(format!("{:.4}", l.error_m));
                        ui.label(format!("{:.3}", l.reward));
                        ui.end_row();
                    }
                });
            Plot::new("landmark_history")
                .height(110.0)
                .include_y(0.0)
                .include_y(1.0)
                .legend(Legend::default())
                .show(ui, |plot| {
                    for (i, h) in self.history.iter().enumerate() {
                        plot.line(Line::new(
                            format!("L{i} reward"),
                            h.iter().copied().collect::<Vec<_>>(),
                        ));
                    }
                });
        }
        ui.separator();
        ui.horizontal(|ui| {
            ui.label("envs, sorted");
            ui.selectable_value(&mut self.sort, EnvSort::ByEnv, "by env");
            ui.selectable_value(&mut self.sort, EnvSort::WorstFirst, "worst first");
        });
        let mut rows: Vec<(u32, f32)> = (0..frame.num_envs)
            .map(|e| {
                let r = frame.env_landmark_rewards(e);
                (
                    e,
                    if r.is_empty() {
                        0.0
                    } else {
                        r.iter().sum::<f32>() / r.len() as f32
                    },
                )
            })
            .collect();
        if self.sort == EnvSort::WorstFirst {
            rows.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        }
        egui::ScrollArea::vertical()
            .max_height(220.0)
            .id_salt("env_rows")
            .show(ui, |ui| {
                for (env, mean) in rows {
                    let text = format!("env {env:>3}  mean landmark reward {mean:.3}");
                    if ui
                        .selectable_label(env == frame.selected_env, text)
                        .clicked()
                    {
                        commands.push(SessionCommand::SelectEnv(env));
                    }
                }
            });
    }
}

/// Solver status of the selected env's plan.
#[derive(Debug, Default)]
pub struct SolverPanel;

impl View for SolverPanel {
    fn title(&self) -> &'static str {
        "Solver"
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &Frame, _commands: &mut Vec<SessionCommand>) {
        ui.heading(self.title());
        match &frame.solver {
            Some(s) => {
                let ok = s.status == "Solved";
                ui.label(format!("solver: {}", s.solver));
                ui.colored_label(
                    if ok {
                        Color32::from_rgb(90, 200, 110)
                    } else {
                        Color32::from_rgb(230, 150, 60)
                    },
                    format!("status: {}", s.status),
                );
                ui.label(format!("iterations: {}", s.iterations));
                ui.label(format!("solve time: {:.3} ms", s.solve_time_secs * 1e3));
            }
            None => {
                ui.label("no solver for this env");
            }
        }
    }
}
