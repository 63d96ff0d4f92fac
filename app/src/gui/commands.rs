//! The one command table: label, shortcut and tooltip of every workbench action. Shortcuts,
//! menus and the help overlay are all generated from [`Command::ALL`].

use eframe::egui;
use egui::{Key, KeyboardShortcut, Modifiers};

/// A workbench action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Pause or resume the session.
    TogglePause,
    /// Advance one control step (pauses).
    StepOnce,
    /// Halve the playback speed.
    SpeedDown,
    /// Double the playback speed.
    SpeedUp,
    /// Reset every env.
    Reset,
    /// Select the next env.
    NextEnv,
    /// Select the previous env.
    PrevEnv,
    /// Keep the camera on the selected env.
    ToggleFollow,
    /// Show every env or only the selected one.
    ToggleAllEnvs,
    /// Show or hide the plan overlays.
    ToggleOverlays,
    /// Push the selected env forward.
    Push,
    /// Command: faster forward.
    CommandForward,
    /// Command: faster backward.
    CommandBackward,
    /// Command: faster to the left.
    CommandLeft,
    /// Command: faster to the right.
    CommandRight,
    /// Command: turn left faster.
    CommandYawLeft,
    /// Command: turn right faster.
    CommandYawRight,
    /// Command: stop.
    CommandStop,
    /// Show the shortcut list.
    ToggleHelp,
}

/// Menu a command appears in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Menu {
    /// Simulation control.
    Sim,
    /// View.
    View,
    /// Velocity command and pushes.
    Command,
    /// Help.
    Help,
}

impl Command {
    /// Every command, in menu order.
    pub const ALL: [Command; 19] = [
        Command::TogglePause,
        Command::StepOnce,
        Command::SpeedDown,
        Command::SpeedUp,
        Command::Reset,
        Command::NextEnv,
        Command::PrevEnv,
        Command::ToggleFollow,
        Command::ToggleAllEnvs,
        Command::ToggleOverlays,
        Command::Push,
        Command::CommandForward,
        Command::CommandBackward,
        Command::CommandLeft,
        Command::CommandRight,
        Command::CommandYawLeft,
        Command::CommandYawRight,
        Command::CommandStop,
        Command::ToggleHelp,
    ];

    /// Menu label.
    pub fn label(self) -> &'static str {
        match self {
            Self::TogglePause => "Pause / resume",
            Self::StepOnce => "Step once",
            Self::SpeedDown => "Slower",
            Self::SpeedUp => "Faster",
            Self::Reset => "Reset envs",
            Self::NextEnv => "Next env",
            Self::PrevEnv => "Previous env",
            Self::ToggleFollow => "Follow selected env",
            Self::ToggleAllEnvs => "All envs / selected only",
            Self::ToggleOverlays => "Plan overlays",
            Self::Push => "Push selected env",
            Self::CommandForward => "Command forward",
            Self::CommandBackward => "Command backward",
            Self::CommandLeft => "Command left",
            Self::CommandRight => "Command right",
            Self::CommandYawLeft => "Command turn left",
            Self::CommandYawRight => "Command turn right",
            Self::CommandStop => "Command stop",
            Self::ToggleHelp => "Keyboard shortcuts",
        }
    }

    /// Tooltip.
    pub fn tooltip(self) -> &'static str {
        match self {
            Self::TogglePause => {
                "Pause or resume stepping; commands still apply at the next step boundary"
            }
            Self::StepOnce => "Advance exactly one control step (pauses first)",
            Self::SpeedDown => "Halve simulated seconds per wall second (down to 1/32)",
            Self::SpeedUp => "Double simulated seconds per wall second (up to 8)",
            Self::Reset => "Reset every env with a new seed (recorded as an event)",
            Self::NextEnv => "Select the next env for overlays and the inspector",
            Self::PrevEnv => "Select the previous env",
            Self::ToggleFollow => "Keep the camera target on the selected env",
            Self::ToggleAllEnvs => "Draw the grid of all envs, or only the selected env",
            Self::ToggleOverlays => {
                "CoM plan, landmarks (coloured by weight), footholds, forces, command"
            }
            Self::Push => {
                "Apply a 30 N s forward impulse to the selected env (recorded as an event)"
            }
            Self::CommandForward => "Forward command +0.1 m/s",
            Self::CommandBackward => "Forward command -0.1 m/s",
            Self::CommandLeft => "Lateral command +0.1 m/s",
            Self::CommandRight => "Lateral command -0.1 m/s",
            Self::CommandYawLeft => "Yaw-rate command +0.2 rad/s",
            Self::CommandYawRight => "Yaw-rate command -0.2 rad/s",
            Self::CommandStop => "Zero velocity command",
            Self::ToggleHelp => "Show this list",
        }
    }

    /// Keyboard shortcut.
    pub fn shortcut(self) -> KeyboardShortcut {
        let plain = |key| KeyboardShortcut::new(Modifiers::NONE, key);
        match self {
            Self::TogglePause => plain(Key::Space),
            Self::StepOnce => plain(Key::ArrowRight),
            Self::SpeedDown => plain(Key::OpenBracket),
            Self::SpeedUp => plain(Key::CloseBracket),
            Self::Reset => plain(Key::Backspace),
            Self::NextEnv => plain(Key::Tab),
            Self::PrevEnv => KeyboardShortcut::new(Modifiers::SHIFT, Key::Tab),
            Self::ToggleFollow => plain(Key::F),
            Self::ToggleAllEnvs => plain(Key::G),
            Self::ToggleOverlays => plain(Key::O),
            Self::Push => plain(Key::P),
            Self::CommandForward => plain(Key::W),
            Self::CommandBackward => plain(Key::S),
            Self::CommandLeft => plain(Key::A),
            Self::CommandRight => plain(Key::D),
            Self::CommandYawLeft => plain(Key::Q),
            Self::CommandYawRight => plain(Key::E),
            Self::CommandStop => plain(Key::X),
            Self::ToggleHelp => plain(Key::F1),
        }
    }

    /// Shortcut as text for menus and the help overlay (e.g. `Space`, `Shift+Tab`).
    pub fn shortcut_text(self) -> String {
        let s = self.shortcut();
        let key = match s.logical_key {
            Key::OpenBracket => "[".to_owned(),
            Key::CloseBracket => "]".to_owned(),
            Key::ArrowRight => "Right".to_owned(),
            k => k.name().to_owned(),
        };
        if s.modifiers.shift {
            format!("Shift+{key}")
        } else {
            key
        }
    }

    /// The menu it belongs to.
    pub fn menu(self) -> Menu {
        match self {
            Self::TogglePause | Self::StepOnce | Self::SpeedDown | Self::SpeedUp | Self::Reset => {
                Menu::Sim
            }
            Self::NextEnv
            | Self::PrevEnv
            | Self::ToggleFollow
            | Self::ToggleAllEnvs
            | Self::ToggleOverlays => Menu::View,
            Self::Push
            | Self::CommandForward
            | Self::CommandBackward
            | Self::CommandLeft
            | Self::CommandRight
            | Self::CommandYawLeft
            | Self::CommandYawRight
            | Self::CommandStop => Menu::Command,
            Self::ToggleHelp => Menu::Help,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortcuts_are_unique_and_match_the_brief() {
        let mut seen = std::collections::HashSet::new();
        for c in Command::ALL {
            assert!(
                seen.insert((c.shortcut().modifiers.shift, c.shortcut().logical_key)),
                "{c:?} reuses a shortcut"
            );
        }
        assert_eq!(Command::TogglePause.shortcut_text(), "Space");
        assert_eq!(Command::StepOnce.shortcut_text(), "Right");
        assert_eq!(Command::SpeedDown.shortcut_text(), "[");
        assert_eq!(Command::SpeedUp.shortcut_text(), "]");
        assert_eq!(Command::NextEnv.shortcut_text(), "Tab");
        assert_eq!(Command::ToggleFollow.shortcut_text(), "F");
        assert_eq!(Command::Push.shortcut_text(), "P");
    }
}

/// The shortcut table's rows (key, label with its tooltip), one per [`Command`], for a
/// `Grid` in the help overlays of the workbench and the replay window.
pub(crate) fn shortcut_rows(ui: &mut egui::Ui) {
    for c in Command::ALL {
        ui.monospace(c.shortcut_text());
        ui.label(c.label()).on_hover_text(c.tooltip());
        ui.end_row();
    }
}

/// The commands whose shortcuts were pressed this frame (consumed from the input), unless a
/// text field has the keyboard. Shift+Tab is tried before Tab: `consume_shortcut` matches
/// modifiers loosely.
pub(crate) fn pressed_commands(ctx: &egui::Context) -> Vec<Command> {
    if ctx.egui_wants_keyboard_input() {
        return Vec::new();
    }
    let mut order: Vec<Command> = Command::ALL.to_vec();
    order.sort_by_key(|c| !c.shortcut().modifiers.shift);
    order
        .into_iter()
        .filter(|c| ctx.input_mut(|i| i.consume_shortcut(&c.shortcut())))
        .collect()
}
