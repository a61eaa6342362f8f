//! `xtiond demo`: the daemon on the bundled recording, with a client in this process printing
//! the live detections it receives over iceoryx2 (an iceoryx2 root of its own, so it never
//! collides with a daemon already running here).

use std::path::PathBuf;
use std::time::Duration;
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

const FIXTURE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");

#[derive(clap::Args)]
pub struct Args {
    /// Recording to play (default: the bundled synthetic table scene).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Classifier model (default: the bundled demo model, if present).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Frames to run for (at the recording's 30 fps).
    #[arg(long, default_value_t = 90)]
    pub frames: u64,
    /// One JSON object per frame instead of text.
    #[arg(long)]
    pub json: bool,
    /// Play as fast as the pipeline goes instead of at the recorded rate.
    #[arg(long)]
    pub fast: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let recording = a
        .recording
        .unwrap_or_else(|| PathBuf::from(FIXTURE_DIR).join("table.xrec"));
    if !recording.exists() {
        anyhow::bail!(
            "recording {} not found (regenerate it with `xtiond gen-fixture`)",
            recording.display()
        );
    }
    // A demo's recording that cannot be read will not heal: say why now, instead of the
    // daemon retrying it like an unplugged camera while the client waits for nothing.
    let is_oni = recording
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("oni"));
    if !is_oni {
        xtiond::formats::recording::RecordingReader::open(&recording)?;
    }
    let mut cfg = Config::default();
    cfg.camera.uri = recording.display().to_string();
    cfg.camera.realtime = !a.fast;
    cfg.camera.looping = true;
    cfg.classify.model = a.model.or_else(|| {
        let p = PathBuf::from(FIXTURE_DIR).join("demo.model.json");
        p.exists().then_some(p)
    });
    // Yaw from the bundled CPH views beside the SVM label model (`classify.pose_model`).
    cfg.classify.pose_model = Some(PathBuf::from(FIXTURE_DIR).join("cph.model.json"))
        .filter(|p| p.exists() && cfg.classify.model.is_some());
    let root = std::env::temp_dir().join(format!("xtiond-demo-{}", std::process::id()));
    cfg.ipc.root = Some(root.clone());
    // Removed however the demo ends (also on an error, or a reader that went away); declared
    // before the daemon, so dropped after it.
    let _root = RemoveOnDrop(root);
    cfg.ipc.prefix = "xtiond-demo".into();
    super::run::install_signal_handlers();
    eprintln!(
        "xtiond demo: playing {} for {} frames{}; the client below reads detections over iceoryx2",
        recording.display(),
        a.frames,
        cfg.classify
            .model
            .as_ref()
            .map(|m| format!(" with model {}", m.display()))
            .unwrap_or_default()
    );
    let daemon = Daemon::start(
        cfg.clone(),
        Options {
            max_frames: Some(a.frames),
            systemd: false,
        },
    )?;
    let (daemon, client) = super::run::client_beside(daemon)?;
    let mut received = 0u64;
    let mut idle_since: Option<std::time::Instant> = None;
    use std::io::Write;
    let stdout = std::io::stdout();
    loop {
        if super::run::stop_requested() {
            break;
        }
        match client.wait(Duration::from_millis(100))? {
            Some(d) => {
                idle_since = None;
                received += 1;
                let mut o = stdout.lock();
                if a.json {
                    writeln!(o, "{}", super::watch::to_json(&client, &d))?;
                } else {
                    write!(o, "{}", super::watch::to_text(&client, &d))?;
                }
                o.flush()?;
            }
            None => {
                if daemon.drained() {
                    // Everything published has been read once the queue stays empty a moment.
                    let t = idle_since.get_or_insert_with(std::time::Instant::now);
                    if t.elapsed() > Duration::from_millis(300) {
                        break;
                    }
                }
            }
        }
    }
    daemon.stop();
    let r = daemon.join()?;
    drop(client);
    eprintln!(
        "xtiond demo: {} frames grabbed, {} processed, {} dropped, {} failed; the client received {}",
        r.frames_in, r.frames_processed, r.frames_dropped_pipeline, r.frames_failed, received
    );
    Ok(())
}

/// A directory removed when this is dropped.
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
