//! egui panels and the eframe app.
