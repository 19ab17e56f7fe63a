//! Messages shared by several subcommands: the progress bar, the detected data format,
//! and the one-line error the binary exits with.

use std::io::IsTerminal;

use gpomcp::config::Config;
use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar on a terminal (hidden otherwise) counting `unit`s.
pub fn progress(total: u64, unit: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}})"
        ))
        .expect("the template is valid"),
    );
    pb
}

/// Says which format a config's data file was read as, when it was detected from the
/// file's content (the library reports it in the config; the binary prints it).
pub fn say_detected(cfg: &Config) {
    if let Some((file, format)) = &cfg.detected_format {
        eprintln!("{}: detected format {format}", file.display());
    }
}

/// A config with a planning deadline gives results that depend on the machine's speed:
/// said once, when it is loaded.
pub fn say_deadline(cfg: &Config) {
    if let Some(ms) = cfg.planner.time_budget_ms {
        eprintln!(
            "planner.time_budget_ms = {ms}: each planning call stops at its deadline, so results depend on this machine's speed and are not bit-reproducible"
        );
    }
}

/// What a config's obstacles leave of the workspace: said once, when it is loaded.
pub fn say_obstacles(cfg: &Config) {
    if let Some(o) = &cfg.obstacles {
        eprintln!("obstacles: {}", o.reach);
    }
}

/// A noisy sensor whose variance the belief's GP noise does not cover: said once, when
/// the config is loaded ([`Config::sensor_noise_warning`]).
pub fn say_sensor_noise(cfg: &Config) {
    if let Some(w) = cfg.sensor_noise_warning() {
        eprintln!("warning: {w}");
    }
}

/// The error and its causes on one line, leaving out a cause whose text the line already
/// holds: many errors spell their source in their own message (thiserror's `{source}`,
/// `{0}` of a `#[from]`), and printing the chain as well said everything twice.
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !line.contains(&c) {
            line.push_str(": ");
            line.push_str(&c);
        }
    }
    line
}
