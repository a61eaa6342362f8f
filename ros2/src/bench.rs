//! `xtiond-ros2 bench`: what the bridge adds, measured end to end on this machine. A daemon
//! plays the demo recording at 30 fps, the bridge (this program, as its own process) runs
//! beside it, and an independent reader, Cyclone DDS's Python binding
//! (`tests/cyclone/reader.py`), takes the detections. Per frame: the daemon's publish time
//! (`publish_time_ns`, read by an iceoryx2 client here) to the moment Cyclone's reader
//! woke with it (wall clock, one host), p50/p90/p99/max; the bridge's CPU (share of one core)
//! and resident memory, sampled every 10 s. Everything stays on loopback.
//!
//! ```text
//! xtiond-ros2 bench --seconds 600
//! ```

use anyhow::Context;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use xtiond_client::client::{Client, Event};
use xtiond_client::IpcConfig;

const READER: &str = include_str!("../tests/cyclone/reader.py");
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures");

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds measured.
    #[arg(long, default_value_t = 60)]
    pub seconds: u64,
    /// Seconds before measuring (DDS discovery, the daemon's first frames).
    #[arg(long, default_value_t = 5)]
    pub warmup: u64,
    /// Recording to play (default: the bundled demo recording).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// The daemon's binary (default: `xtiond` beside this program, else on PATH).
    #[arg(long)]
    pub daemon: Option<PathBuf>,
    /// DDS domain of the run.
    #[arg(long, default_value_t = 230)]
    pub domain: u16,
    /// Also write every frame's times here (CSV: capture, daemon publish, reader receive; ns
    /// since the epoch), to look at the tail.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child; SIGTERM first so that the daemon releases its
        // services, then the kill below if it has not gone.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.0.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(cmd: &mut Command, log: &Path) -> anyhow::Result<Proc> {
    let f = std::fs::File::create(log)?;
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .with_context(|| format!("starting {cmd:?}"))?;
    Ok(Proc(child))
}

/// CPU time (user + system, seconds) and resident set (kB) of a process.
fn usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = stat.rsplit_once(") ")?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime), counted from the state field (3rd).
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some((ticks / hz, rss))
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let recording = a
        .recording
        .clone()
        .unwrap_or_else(|| PathBuf::from(FIXTURES).join("table.xrec"));
    anyhow::ensure!(
        recording.exists(),
        "recording {} not found",
        recording.display()
    );
    let daemon_bin = a.daemon.clone().unwrap_or_else(|| {
        let beside = std::env::current_exe()
            .ok()
            .map(|p| p.with_file_name("xtiond"));
        beside
            .filter(|p| p.exists())
            .unwrap_or_else(|| PathBuf::from("xtiond"))
    });
    let ok = Command::new("python3")
        .args(["-c", "import cyclonedds.domain"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    anyhow::ensure!(
        ok,
        "python3 with the `cyclonedds` module is needed (pip install cyclonedds)"
    );
    let dir = std::env::temp_dir().join(format!("xtiond-ros2-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = measure(&a, &recording, &daemon_bin, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn measure(a: &Args, recording: &Path, daemon_bin: &Path, dir: &Path) -> anyhow::Result<()> {
    let ipc = IpcConfig {
        prefix: format!("bench{}", std::process::id()),
        root: Some(dir.join("iox")),
        ..IpcConfig::default()
    };
    let model = Path::new(FIXTURES).join("demo.model.json");
    let pose = Path::new(FIXTURES).join("cph.model.json");
    let mut text = format!(
        "[camera]\nuri = {:?}\nrealtime = true\nlooping = true\n\n",
        recording.display().to_string()
    );
    if model.exists() && pose.exists() {
        text += &format!(
            "[classify]\nmodel = {:?}\npose_model = {:?}\n\n",
            model.display().to_string(),
            pose.display().to_string()
        );
    }
    text += &format!(
        "[ipc]\nprefix = \"{}\"\nroot = {:?}\n\n[ros2]\nnamespace = \"bench\"\ndomain_id = {}\nnetworks = [\"127.0.0.1\"]\n",
        ipc.prefix,
        dir.join("iox").display().to_string(),
        a.domain
    );
    let cfg = dir.join("xtiond.toml");
    std::fs::write(&cfg, text)?;
    let script = dir.join("reader.py");
    std::fs::write(&script, READER)?;
    let load_before = loadavg();
    let _daemon = spawn(
        Command::new(daemon_bin).args(["run", "--config"]).arg(&cfg),
        &dir.join("daemon.log"),
    )?;
    let bridge = spawn(
        Command::new(std::env::current_exe()?)
            .arg("--config")
            .arg(&cfg),
        &dir.join("bridge.log"),
    )?;
    let total = a.warmup + a.seconds + 30;
    let mut reader = Command::new("python3")
        .arg(&script)
        .args([
            "--domain",
            &a.domain.to_string(),
            "--summary",
            "--seconds",
            &total.to_string(),
        ])
        .args(["--topic", "detections=rt/bench/detections"])
        .args(["--topic", "status=rt/bench/status"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting the Cyclone reader")?;
    let out = reader.stdout.take().context("reader stdout")?;
    let _reader = Proc(reader);
    // Detections as (stamp, receive time); the bridge's own latency (p50, p99 µs of each
    // second) from its status.
    let (tx, rx) = mpsc::channel::<(u64, u64)>();
    let (own_tx, own_rx) = mpsc::channel::<(u64, u64, u64)>();
    let bridge_entry = format!("{}: ros2 bridge", ipc.prefix);
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else {
                continue;
            };
            let r = v["recv_ns"].as_u64().unwrap_or(0);
            if let Some(s) = v["stamp_ns"].as_u64() {
                if tx.send((s, r)).is_err() {
                    break;
                }
            }
            let own = &v["values"][&bridge_entry];
            let num = |k: &str| own[k].as_str().and_then(|t| t.parse::<u64>().ok());
            if let (Some(p50), Some(p99)) = (num("latency_p50_us"), num("latency_p99_us")) {
                let _ = own_tx.send((r, p50, p99));
            }
        }
    });
    let client = Client::builder(&ipc)
        .wait_for_daemon(Duration::from_secs(30))
        .connect()
        .context("the daemon did not come up (see its log)")?;
    let begin = Instant::now() + Duration::from_secs(a.warmup);
    let end = begin + Duration::from_secs(a.seconds);
    let mut published = std::collections::HashMap::<u64, u64>::new();
    let mut received = Vec::<(u64, u64)>::new();
    let mut samples = Vec::<(f64, f64, u64)>::new();
    let mut next_sample = begin;
    let bridge_pid = bridge.0.id();
    while Instant::now() < end {
        if let Some(Event::Detections(d)) = client.next(Duration::from_millis(50))? {
            if Instant::now() >= begin {
                published.insert(d.grab_time_ns, d.publish_time_ns);
            }
        }
        received.extend(rx.try_iter());
        if Instant::now() >= next_sample {
            let t = begin.elapsed().as_secs_f64();
            if let Some((cpu, rss)) = usage(bridge_pid) {
                samples.push((t, cpu, rss));
            }
            next_sample += Duration::from_secs(10);
        }
    }
    if let Some((cpu, rss)) = usage(bridge_pid) {
        samples.push((a.seconds as f64, cpu, rss));
    }
    std::thread::sleep(Duration::from_secs(1));
    received.extend(rx.try_iter());
    let load_after = loadavg();
    let now = xtiond_client::frame::wall_now_ns();
    let window = (now - (a.seconds + 1) * 1_000_000_000)..(now - 1_000_000_000);
    let own: Vec<(u64, u64)> = own_rx
        .try_iter()
        .filter(|(r, ..)| window.contains(r))
        .map(|(_, p50, p99)| (p50, p99))
        .collect();
    let got: std::collections::HashMap<u64, u64> = received.into_iter().collect();
    let mut lat: Vec<u64> = published
        .iter()
        .filter_map(|(stamp, publish)| got.get(stamp).map(|r| r.saturating_sub(*publish)))
        .collect();
    if let Some(path) = &a.csv {
        let mut rows: Vec<(u64, u64, u64)> = published
            .iter()
            .filter_map(|(stamp, publish)| got.get(stamp).map(|r| (*stamp, *publish, *r)))
            .collect();
        rows.sort_unstable();
        let mut text = String::from("capture_ns,publish_ns,receive_ns\n");
        for (c, p, r) in rows {
            text += &format!("{c},{p},{r}\n");
        }
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    lat.sort_unstable();
    let missing = published.len() - lat.len();
    println!(
        "xtiond-ros2 bench: {} s at 30 fps ({}), domain {}, loopback",
        a.seconds,
        recording.display(),
        a.domain
    );
    println!("load average: {load_before} before, {load_after} after");
    println!(
        "daemon publish -> Cyclone reader: {} frames, {missing} missing; p50 {:.3} ms, p90 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        lat.len(),
        quantile(&lat, 0.5) as f64 / 1e6,
        quantile(&lat, 0.9) as f64 / 1e6,
        quantile(&lat, 0.99) as f64 / 1e6,
        lat.last().copied().unwrap_or(0) as f64 / 1e6
    );
    if !own.is_empty() {
        let mut p50: Vec<u64> = own.iter().map(|o| o.0).collect();
        let mut p99: Vec<u64> = own.iter().map(|o| o.1).collect();
        p50.sort_unstable();
        p99.sort_unstable();
        println!(
            "of which the bridge (daemon publish -> its DDS write done), per second over {} s: \
             p50 {:.3} ms (median), p99 {:.3} ms (median), {:.3} ms (worst second)",
            own.len(),
            quantile(&p50, 0.5) as f64 / 1e3,
            quantile(&p99, 0.5) as f64 / 1e3,
            p99.last().copied().unwrap_or(0) as f64 / 1e3
        );
    }
    if let (Some(first), Some(last)) = (samples.first(), samples.last()) {
        let cpu = (last.1 - first.1) / (last.0 - first.0).max(1e-9) * 100.0;
        let max_rss = samples.iter().map(|s| s.2).max().unwrap_or(0);
        println!(
            "bridge: CPU {cpu:.2} % of a core; RSS {} kB at the start, {} kB at the end, {max_rss} kB at most",
            first.2, last.2
        );
        let step = (samples.len() / 10).max(1);
        let series: Vec<String> = samples
            .iter()
            .step_by(step)
            .map(|s| format!("{:.0}s {}kB", s.0, s.2))
            .collect();
        println!("bridge RSS over the run: {}", series.join(", "));
    }
    anyhow::ensure!(
        !lat.is_empty(),
        "the reader received no detections (see {})",
        dir.display()
    );
    Ok(())
}
