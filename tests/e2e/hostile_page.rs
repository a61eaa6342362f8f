//! Hostile clients of the operator page, over real HTTP on loopback against a daemon on the
//! bundled recording: a web page on a rebinding name, clients that send a byte at a time,
//! repeated headers, a hostile model path through `POST /api/set`, and twenty clients polling
//! the picture as fast as they can (one encoding per picture, no frame lost by the pipeline).

use crate::common;
use common::fixture;

use common::http::{get, request, Response};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use xtiond::daemon::{Daemon, Options};

/// The demo daemon with its page (answering to `hosts` too), once the page serves its status.
fn start(tag: &str, hosts: &[&str]) -> (Daemon, SocketAddr, tempfile::TempDir) {
    let (ipc, dir) = common::isolated_ipc(tag);
    let mut cfg = common::page_config(ipc);
    cfg.ui.hosts = hosts.iter().map(|h| h.to_string()).collect();
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
    let addr = daemon.ui_addr().unwrap();
    get_until(addr, "/api/status", |r| r.status == 200);
    (daemon, addr, dir)
}

/// GET until `ok` holds, for up to 30 s.
fn get_until(addr: SocketAddr, path: &str, ok: impl Fn(&Response) -> bool) -> Response {
    common::http::get_until(addr, path, 30, ok)
}

/// Send `raw` as the whole request and read the whole answer.
fn raw(addr: SocketAddr, raw: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    s.write_all(raw.as_bytes()).unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out
}

#[test]
fn a_rebinding_name_can_neither_read_nor_set() {
    let (daemon, addr, _dir) = start("pg-rebind", &["robot-3.local"]);
    let port = addr.port();
    let evil = format!("evil.example:{port}");
    let origin = format!("http://{evil}");
    // A page on evil.example (resolving to 127.0.0.1) sends its own name as Host, and a
    // matching Origin: refused before anything is read or changed.
    for (method, path, body) in [
        ("GET", "/api/config", ""),
        ("GET", "/api/detections", ""),
        ("POST", "/api/set", "classify.threshold=0.9"),
    ] {
        let answer = raw(
            addr,
            &format!(
                "{method} {path} HTTP/1.1\r\nHost: {evil}\r\nOrigin: {origin}\r\nX-Xtiond: 1\r\n\
                 Content-Length: {}\r\n\r\n{body}",
                body.len()
            ),
        );
        assert!(
            answer.starts_with("HTTP/1.1 421"),
            "{method} {path}: {answer}"
        );
        assert!(answer.contains("ui.hosts"), "{answer}");
        assert!(
            !answer.contains("voxel_leaf"),
            "the configuration leaked: {answer}"
        );
    }
    assert_eq!(daemon.config().classify.threshold, 0.5);
    // No Host at all: refused too.
    let answer = raw(addr, "GET /api/config HTTP/1.1\r\n\r\n");
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    // The configured name, localhost and the address itself are answered.
    for host in [
        format!("robot-3.local:{port}"),
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
    ] {
        let answer = raw(
            addr,
            &format!("GET /api/config HTTP/1.1\r\nHost: {host}\r\n\r\n"),
        );
        assert!(answer.starts_with("HTTP/1.1 200"), "{host}: {answer}");
    }
    daemon.stop();
    daemon.join().unwrap();
}

#[test]
fn repeated_headers_and_hostile_model_paths_are_refused() {
    let (daemon, addr, dir) = start("pg-headers", &[]);
    let answer = raw(
        addr,
        &format!(
            "POST /api/set HTTP/1.1\r\nHost: {addr}\r\nX-Xtiond: 1\r\nContent-Length: 5\r\n\
             Content-Length: 22\r\n\r\nclassify.threshold=0.9"
        ),
    );
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    assert!(answer.contains("more than one content-length"), "{answer}");
    let answer = raw(
        addr,
        &format!("GET / HTTP/1.1\r\nHost: {addr}\r\nHost: evil.example\r\n\r\n"),
    );
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    // POST /api/set takes the same checks as `xtiond set`: a device, a FIFO, a text file.
    let fifo = dir.path().join("m.fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo in our own temporary directory.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let version = daemon.report();
    for (path, says) in [
        ("/dev/zero".to_string(), "character device"),
        (fifo.display().to_string(), "FIFO"),
        ("/etc/passwd".to_string(), "not valid JSON"),
    ] {
        let r = request(
            addr,
            "POST",
            "/api/set",
            &[("X-Xtiond", "1")],
            format!("classify.model=\"{path}\"").as_bytes(),
            Duration::from_secs(20),
        )
        .unwrap();
        assert_eq!(r.status, 409, "{path}: {}", r.text());
        assert_eq!(r.json()["ok"], false);
        assert!(
            r.json()["error"].as_str().unwrap().contains(says),
            "{}",
            r.text()
        );
    }
    assert_eq!(
        daemon.config().classify.model,
        Some(fixture("demo.model.json"))
    );
    // Frames kept coming through it all.
    std::thread::sleep(Duration::from_millis(300));
    assert!(daemon.report().frames_processed > version.frames_processed);
    daemon.stop();
    assert_eq!(daemon.join().unwrap().frames_failed, 0);
}

#[test]
fn clients_sending_a_byte_at_a_time_are_cut_off_at_the_deadline() {
    let (daemon, addr, _dir) = start("pg-loris", &[]);
    // Sixteen clients that trickle a request a byte every 300 ms (never idle long enough for
    // the idle timeout).
    let t0 = Instant::now();
    let lorises: Vec<_> = (0..16)
        .map(|_| {
            std::thread::spawn(move || {
                let mut s = TcpStream::connect(addr).unwrap();
                s.set_read_timeout(Some(Duration::from_millis(300))).unwrap();
                let req = b"GET /api/status HTTP/1.1\r\nX-Padding: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa";
                let mut answer = Vec::new();
                for b in req.iter().cycle().take(200) {
                    if s.write_all(&[*b]).is_err() {
                        break;
                    }
                    let mut buf = [0u8; 512];
                    match s.read(&mut buf) {
                        Ok(0) => break,
                        Ok(n) => {
                            answer.extend_from_slice(&buf[..n]);
                        }
                        Err(_) => {}
                    }
                }
                let _ = s.read_to_end(&mut answer);
                (String::from_utf8_lossy(&answer).into_owned(), Instant::now())
            })
        })
        .collect();
    std::thread::sleep(Duration::from_secs(1));
    // Meanwhile: more from the same address are refused at once (not left waiting).
    let t = Instant::now();
    let r = get(addr, "/api/status").unwrap();
    assert_eq!(r.status, 503, "{}", r.text());
    assert!(r.text().contains("too many connections"), "{}", r.text());
    assert!(t.elapsed() < Duration::from_secs(3));
    let mut timed_out = 0;
    for l in lorises {
        let (answer, ended) = l.join().unwrap();
        // Each was answered 408 at the request deadline or 503 at once; none was served
        // or held for the whole trickle (200 bytes at 300 ms = 60 s).
        assert!(
            answer.starts_with("HTTP/1.1 408") || answer.starts_with("HTTP/1.1 503"),
            "{answer}"
        );
        timed_out += answer.starts_with("HTTP/1.1 408") as usize;
        assert!(ended.duration_since(t0) < Duration::from_secs(20));
    }
    assert_eq!(timed_out, xtiond::ui::MAX_PER_CLIENT, "one address's slots");
    // Once they are cut off, the page serves again.
    let r = get_until(addr, "/api/status", |r| r.status == 200);
    assert!(r.json()["frames_processed"].as_u64().unwrap() > 0);
    daemon.stop();
    daemon.join().unwrap();
}

#[test]
fn twenty_pollers_share_one_encoding_per_picture_and_cost_the_pipeline_no_frame() {
    let (daemon, addr, _dir) = start("pg-poll", &[]);
    assert_eq!(get(addr, "/api/frame.png").unwrap().status, 200);
    let polling = Duration::from_secs(10);
    // What this machine drops by itself (other work on it) over as long, with no poller.
    let quiet = daemon.report();
    std::thread::sleep(polling);
    let before = daemon.report();
    let baseline = before.frames_dropped_pipeline - quiet.frames_dropped_pipeline;
    let encoded_before = daemon.ui_pictures_encoded();
    let t0 = Instant::now();
    let pollers: Vec<_> = (0..20)
        .map(|_| {
            std::thread::spawn(move || {
                // The clients' own work (here in the daemon's process) runs at the page's
                // priority: what is measured is what the page costs the pipeline, not what
                // the test's clients cost the machine.
                xtiond::ui::run_below_pipeline(xtiond::ui::CONNECTION_NICE);
                let (mut ok, mut other) = (0u64, 0u64);
                while t0.elapsed() < polling {
                    match get(addr, "/api/frame.png") {
                        Ok(r) if r.status == 200 => ok += 1,
                        _ => other += 1,
                    }
                }
                (ok, other)
            })
        })
        .collect();
    let (mut ok, mut other) = (0, 0);
    for p in pollers {
        let (a, b) = p.join().unwrap();
        ok += a;
        other += b;
    }
    let secs = t0.elapsed().as_secs_f64();
    let after = daemon.report();
    let encoded = daemon.ui_pictures_encoded() - encoded_before;
    let frames = after.frames_processed - before.frames_processed;
    let dropped = after.frames_dropped_pipeline - before.frames_dropped_pipeline;
    eprintln!(
        "20 pollers, {secs:.1} s: {ok} pictures served ({other} refused), {encoded} encodings, \
         {frames} frames processed, {dropped} dropped ({baseline} in as long before, no poller)"
    );
    assert!(ok > 20, "the pollers got {ok} pictures");
    // One encoding serves every client: at most one per frame, at most 10 a second.
    assert!(encoded <= frames, "{encoded} encodings for {frames} frames");
    assert!(
        encoded as f64 <= secs * xtiond::ui::png::MAX_RATE as f64 + 2.0,
        "{encoded} encodings in {secs:.1} s"
    );
    assert!(ok > encoded, "each encoding served several clients");
    // The pipeline lost no frame to the page: about what the machine's other work cost it in
    // as long without pollers (0 on an idle machine; on a busy one, drops vary from one
    // 10 s to the next).
    assert!(
        dropped <= 2 * baseline + 3,
        "the pipeline dropped {dropped} frames while the page was polled, {baseline} without"
    );
    assert_eq!(after.frames_failed, 0);
    daemon.stop();
    daemon.join().unwrap();
}

/// A connection to `to` from the loopback address `from` (127.0.0.N), as another process on
/// this machine can make.
fn connect_from(from: std::net::Ipv4Addr, to: SocketAddr) -> TcpStream {
    use std::os::fd::FromRawFd;
    let SocketAddr::V4(to) = to else {
        panic!("IPv4 only")
    };
    let sa = |ip: std::net::Ipv4Addr, port: u16| libc::sockaddr_in {
        sin_family: libc::AF_INET as libc::sa_family_t,
        sin_port: port.to_be(),
        sin_addr: libc::in_addr {
            s_addr: u32::from(ip).to_be(),
        },
        sin_zero: [0; 8],
    };
    let len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
    // SAFETY: a socket of our own, bound and connected with valid sockaddr_in values, then
    // owned by the TcpStream.
    unsafe {
        let fd = libc::socket(libc::AF_INET, libc::SOCK_STREAM | libc::SOCK_CLOEXEC, 0);
        assert!(fd >= 0);
        let local = sa(from, 0);
        let r = libc::bind(fd, &local as *const _ as *const libc::sockaddr, len);
        assert_eq!(r, 0, "bind {from}: {}", std::io::Error::last_os_error());
        let remote = sa(*to.ip(), to.port());
        let r = libc::connect(fd, &remote as *const _ as *const libc::sockaddr, len);
        assert_eq!(r, 0, "connect: {}", std::io::Error::last_os_error());
        TcpStream::from_raw_fd(fd)
    }
}

#[test]
fn requests_two_parsers_could_read_differently_are_refused_and_loopback_is_one_client() {
    let (daemon, addr, _dir) = start("pg-strict", &[]);
    let post = |headers: &str, body: &str| {
        raw(
            addr,
            &format!("POST /api/set HTTP/1.1\r\nHost: {addr}\r\n{headers}\r\n{body}"),
        )
    };
    let set = "classify.threshold=0.9";
    for (headers, status, says) in [
        (
            "X-Xtiond : 1\r\nContent-Length: 22\r\n",
            "400",
            "token right before the colon",
        ),
        (
            "X-Xtiond: 1\r\nContent-Length: +22\r\n",
            "400",
            "bad Content-Length",
        ),
        (
            "X-Xtiond: 1\r\nTransfer-Encoding: chunked\r\nContent-Length: 22\r\n",
            "400",
            "both Transfer-Encoding and Content-Length",
        ),
    ] {
        let answer = post(headers, set);
        assert!(
            answer.starts_with(&format!("HTTP/1.1 {status}")) && answer.contains(says),
            "{headers:?}: {answer}"
        );
    }
    let answer = raw(
        addr,
        &format!("GET /api/status HTTP/1.9\r\nHost: {addr}\r\n\r\n"),
    );
    assert!(answer.starts_with("HTTP/1.1 505"), "{answer}");
    // A change longer than one control request can carry: 413 naming the limit, at once.
    for n in [3_000, 40_000] {
        let body = format!("classify.threshold=0.9\n{}", "#".repeat(n));
        let t = Instant::now();
        let r = request(
            addr,
            "POST",
            "/api/set",
            &[("X-Xtiond", "1")],
            body.as_bytes(),
            Duration::from_secs(20),
        )
        .unwrap();
        assert_eq!(r.status, 413, "{n}: {}", r.text());
        assert!(r.text().contains("2047"), "{}", r.text());
        assert!(t.elapsed() < Duration::from_secs(3), "{:?}", t.elapsed());
    }
    assert_eq!(daemon.config().classify.threshold, 0.5);
    // Eight connections from 127.0.0.2-.5 that send nothing take this machine's slots: a
    // ninth, from yet another loopback address, is refused at once.
    let idle: Vec<TcpStream> = (0..8)
        .map(|i| connect_from(std::net::Ipv4Addr::new(127, 0, 0, 2 + i / 2), addr))
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    let mut ninth = connect_from(std::net::Ipv4Addr::new(127, 0, 0, 6), addr);
    ninth
        .set_read_timeout(Some(Duration::from_secs(3)))
        .unwrap();
    ninth
        .write_all(format!("GET /api/status HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .unwrap();
    let mut answer = String::new();
    let _ = ninth.read_to_string(&mut answer);
    assert!(answer.starts_with("HTTP/1.1 503"), "{answer}");
    assert!(answer.contains("this machine"), "{answer}");
    drop(idle);
    get_until(addr, "/api/status", |r| r.status == 200);
    daemon.stop();
    daemon.join().unwrap();
}
