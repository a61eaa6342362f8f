//! `xtiond watch`: print the detections a running daemon publishes.

use std::time::Duration;
use xtiond_client::client::Client;
use xtiond_client::transport::detections::{Detections, MAX_OBJECTS};

#[derive(clap::Args)]
pub struct Args {
    /// One JSON object per frame.
    #[arg(long)]
    pub json: bool,
    /// Stop after this many frames.
    #[arg(long)]
    pub count: Option<u64>,
    /// Give up if no detections arrive for this long (seconds).
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub daemon: super::args::DaemonArgs,
}

/// One frame's detections as JSON, label names resolved.
pub fn to_json(client: &Client, d: &Detections) -> serde_json::Value {
    xtiond_client::client::detections_json(d, |id| client.label_name(id))
}

/// Human-readable lines for one frame, label names from `client`.
pub fn to_text(client: &Client, d: &Detections) -> String {
    text_lines(d, |id| client.label_name(id))
}

/// Human-readable lines for one frame: a line for the frame (with the objects found beyond
/// the message's 64 that it does not carry, if any), then one per object.
pub fn text_lines(d: &Detections, label_name: impl Fn(i32) -> String) -> String {
    let mut s = format!(
        "frame {:>6}  {:>2} objects{}  latency {:>5.2} ms  in the {} frame{}\n",
        d.frame_index,
        d.num_objects,
        if d.truncated > 0 {
            format!(
                " (+{} not carried: over {MAX_OBJECTS} in the frame)",
                d.truncated
            )
        } else {
            String::new()
        },
        d.latency_us as f64 / 1000.0,
        xtiond_client::transport::detections::frame_name(d.frame),
        if d.no_plane != 0 {
            " (no support plane: the table frame is not available)"
        } else {
            ""
        }
    );
    for o in d.objects() {
        s.push_str(&format!(
            "  #{:<4} {:<16} p={:.2} p_unknown={:.2} ({} passes)  at ({:+.3}, {:+.3}, {:+.3}) m  yaw {:+.0}°  {:.0}x{:.0}x{:.0} mm  {} pts\n",
            o.track_id,
            // A name is printed escaped: a label table cannot write control characters to
            // the terminal.
            label_name(o.label_id).escape_debug().to_string(),
            o.probability,
            o.p_unknown,
            o.passes,
            o.position[0],
            o.position[1],
            o.position[2],
            o.yaw.to_degrees(),
            o.extents[0] * 1000.0,
            o.extents[1] * 1000.0,
            o.extents[2] * 1000.0,
            o.points
        ));
    }
    s
}

/// Print detections until `count` frames, a timeout, or `stop()` says so.
pub fn print_loop(
    client: &Client,
    json: bool,
    count: Option<u64>,
    timeout: Duration,
    stop: impl Fn() -> bool,
) -> anyhow::Result<u64> {
    use std::io::Write;
    let mut n = 0;
    let mut last = std::time::Instant::now();
    let out = std::io::stdout();
    while count.is_none_or(|c| n < c) && !stop() {
        match client.wait(Duration::from_millis(200))? {
            Some(d) => {
                let mut o = out.lock();
                if json {
                    writeln!(o, "{}", to_json(client, &d))?;
                } else {
                    write!(o, "{}", to_text(client, &d))?;
                }
                o.flush()?;
                n += 1;
                last = std::time::Instant::now();
            }
            None if last.elapsed() > timeout => {
                anyhow::bail!("no detections for {:.1} s (is the daemon running and its camera streaming? see `xtiond status`)", timeout.as_secs_f64())
            }
            None => {}
        }
    }
    Ok(n)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let ipc = a.daemon.resolve()?;
    let client = Client::builder(&ipc)
        .wait_for_daemon(Duration::from_secs_f64(a.timeout.min(5.0)))
        .connect()?;
    super::run::install_signal_handlers();
    print_loop(
        &client,
        a.json,
        a.count,
        Duration::from_secs_f64(a.timeout),
        super::run::stop_requested,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_says_when_objects_were_not_carried() {
        let mut d = Detections {
            frame_index: 12,
            num_objects: 1,
            ..Default::default()
        };
        let line = |d: &Detections| text_lines(d, |_| "nut".into());
        assert!(!line(&d).contains("not carried"), "{}", line(&d));
        d.num_objects = MAX_OBJECTS as u32;
        d.truncated = 3;
        let text = line(&d);
        let first = text.lines().next().unwrap();
        assert!(
            first.contains("64 objects (+3 not carried: over 64 in the frame)"),
            "{first}"
        );
        assert_eq!(text.lines().count(), 1 + MAX_OBJECTS);
    }
}
