//! hello-controller: prints what xtiond detects, with label names, and what happens to the
//! daemon (gone, back, restarted).
//!
//! ```sh
//! cargo run --release -- [--prefix P] [--root DIR] [--count N]
//! ```

use std::time::Duration;
use xtiond_client::client::{Client, Event};
use xtiond_client::IpcConfig;

fn main() {
    let mut cfg = IpcConfig::default();
    let mut count = u64::MAX;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| usage(&a));
        match a.as_str() {
            "--prefix" => cfg.prefix = value(),
            "--root" => cfg.root = Some(value().into()),
            "--count" => count = value().parse().unwrap_or_else(|_| usage("--count")),
            _ => usage(&a),
        }
    }
    let client = match Client::builder(&cfg)
        .wait_for_daemon(Duration::from_secs(10))
        .connect()
    {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hello-controller: {e}");
            std::process::exit(1);
        }
    };
    match client.status(Duration::from_secs(5)) {
        Ok(s) => println!("daemon pid {} on {}", s.pid, s.device_name()),
        Err(e) => eprintln!("hello-controller: no status: {e}"),
    }
    let mut received = 0;
    while received < count {
        match client.next(Duration::from_secs(1)) {
            Ok(Some(Event::Detections(d))) => {
                received += 1;
                println!(
                    "frame {} (sequence {}): {} objects",
                    d.frame_index, d.sequence, d.num_objects
                );
                for o in d.objects() {
                    let [x, y, z] = o.position;
                    println!(
                        "  track {:3} {:16} p={:.2} at ({x:+.3}, {y:+.3}, {z:.3}) m",
                        o.track_id,
                        client.label_name(o.label_id),
                        o.probability
                    );
                }
            }
            Ok(Some(Event::Gone { reason, silent_for })) => {
                println!("daemon gone ({reason:?}, silent for {silent_for:?}): waiting for it")
            }
            Ok(Some(Event::Back)) => println!("daemon back"),
            Ok(Some(Event::Restarted { pid })) => println!("a new daemon, pid {pid}"),
            Ok(None) => {}
            Err(e) => {
                eprintln!("hello-controller: {e}");
                std::process::exit(1);
            }
        }
    }
}

fn usage(arg: &str) -> ! {
    eprintln!("hello-controller: bad argument {arg}\nusage: hello-controller [--prefix P] [--root DIR] [--count N]");
    std::process::exit(2);
}
