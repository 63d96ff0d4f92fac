//! Shared by the Xvfb tests: a private X display for the real `mpcrl gui` binary, screenshots
//! with ImageMagick's `import`, and a blank-image check.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Whether `tool` is on PATH.
pub fn installed(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// `false` (after a printed skip message) when Xvfb or `import` is missing; panics instead when
/// CI requires the checks (`MPCRL_REQUIRE_PYTHON_CHECKS=1`, CI installs both).
pub fn tools_or_skip(test: &str) -> bool {
    if installed("Xvfb") && installed("import") {
        return true;
    }
    assert!(
        std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1"),
        "{test}: Xvfb and ImageMagick are required"
    );
    eprintln!("skipping {test}: Xvfb or ImageMagick `import` not installed");
    false
}

/// A 1440×900 Xvfb server on its own display, killed on drop.
pub struct Xvfb {
    /// `:N`.
    pub display: String,
    server: Child,
}

impl Xvfb {
    /// Starts a server on the first free display from `base + pid % 300` on (each test file
    /// passes its own `base`, so test binaries running at once start apart) and waits for its
    /// socket. A display whose lock file exists is skipped, and a server that exits at once
    /// (display taken after all) is replaced by one on the next display: a killed server's
    /// stale socket would otherwise look like a running one.
    pub fn start(base: u32) -> Self {
        let first = base + std::process::id() % 300;
        for n in first..first + 64 {
            if Path::new(&format!("/tmp/.X{n}-lock")).exists() {
                continue;
            }
            let display = format!(":{n}");
            let mut server = Command::new("Xvfb")
                .args([
                    display.as_str(),
                    "-screen",
                    "0",
                    "1440x900x24",
                    "-nolisten",
                    "tcp",
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("start Xvfb");
            let lock = PathBuf::from(format!("/tmp/.X{n}-lock"));
            let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
            let deadline = Instant::now() + Duration::from_secs(10);
            let mut exited = false;
            while Instant::now() < deadline {
                if server.try_wait().ok().flatten().is_some() {
                    exited = true;
                    break;
                }
                if socket.exists() && lock.exists() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            if !exited {
                return Self { display, server };
            }
        }
        panic!("no free X display in {first}..{}", first + 64);
    }

    /// `mpcrl <args>` on this display (stdout/stderr piped).
    pub fn mpcrl(&self) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_mpcrl"));
        c.env("DISPLAY", &self.display)
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    }

    /// A screenshot of the root window into `path`; whether `import` succeeded.
    pub fn screenshot(&self, path: &Path) -> bool {
        Command::new("import")
            .args(["-window", "root"])
            .arg(path)
            .env("DISPLAY", &self.display)
            .status()
            .is_ok_and(|s| s.success())
    }
}

impl Drop for Xvfb {
    /// SIGTERM first, so that the server removes its lock file and socket; SIGKILL after 2 s.
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .arg(self.server.id().to_string())
            .status();
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline {
            if self.server.try_wait().ok().flatten().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.server.kill();
        let _ = self.server.wait();
    }
}

/// Distinct colours on a 9-pixel grid (a blank root window has one).
pub fn colours(image: &image::RgbaImage) -> usize {
    let mut seen = std::collections::HashSet::new();
    for y in (0..image.height()).step_by(9) {
        for x in (0..image.width()).step_by(9) {
            seen.insert(image.get_pixel(x, y).0);
        }
    }
    seen.len()
}
