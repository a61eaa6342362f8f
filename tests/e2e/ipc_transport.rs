//! The iceoryx2 services, really published and received across threads.

use crate::common;

use std::time::Duration;
use xtiond_client::frame::RawFrame;
use xtiond_client::transport::control::{ControlClient, ControlServer, OP_SET};
use xtiond_client::transport::detections::{
    DetectionsPublisher, DetectionsSubscriber, PublisherLiveness,
};
use xtiond_client::transport::frames::{FramePublisher, FrameSubscriber};
use xtiond_client::transport::labels::{LabelTable, LabelsPublisher, LabelsSubscriber};
use xtiond_client::transport::{node, IpcError};

#[test]
fn frames_are_written_in_place_and_received_without_copy() {
    let (mut cfg, _dir) = common::isolated_ipc("frames");
    // A queue of 2, so that the overflow below is seen with 3 frames.
    cfg.frame_buffer = 2;
    let mut publisher = FramePublisher::create(&cfg).unwrap();
    let sub = FrameSubscriber::open(&cfg, "test-sub").unwrap();
    let cfg2 = cfg.clone();
    let reader = std::thread::spawn(move || {
        let sub2 = FrameSubscriber::open(&cfg2, "test-sub2").unwrap();
        let mut got = Vec::new();
        while got.len() < 3 {
            if let Some(s) = sub2.receive_timeout(Duration::from_secs(5)).unwrap() {
                let f: &RawFrame = s.payload();
                got.push((
                    f.header.sequence,
                    f.header.index,
                    f.depth()[7],
                    f.color()[5],
                ));
            } else {
                break;
            }
        }
        got
    });
    std::thread::sleep(Duration::from_millis(200));
    for i in 0..3u64 {
        let r: Result<u64, ()> = publisher
            .publish_with(|f| {
                f.header.index = 100 + i;
                f.header.depth_width = 8;
                f.header.depth_height = 2;
                f.header.color_width = 8;
                f.header.color_height = 2;
                f.depth_mut()[7] = 1000 + i as u16;
                f.color_mut()[5] = 7 + i as u8;
                Ok(())
            })
            .unwrap();
        assert_eq!(r.unwrap(), i);
        std::thread::sleep(Duration::from_millis(20));
    }
    let got = reader.join().unwrap();
    assert_eq!(
        got,
        vec![(0, 100, 1000, 7), (1, 101, 1001, 8), (2, 102, 1002, 9)]
    );
    // The first subscriber has its own queue (buffer 2, safe overflow: the oldest is dropped).
    let a = sub.try_receive().unwrap().unwrap();
    let b = sub.try_receive().unwrap().unwrap();
    assert_eq!(
        (a.payload().header.sequence, b.payload().header.sequence),
        (1, 2)
    );
    assert!(sub.try_receive().unwrap().is_none());
    // A failed fill publishes nothing.
    let r: Result<u64, &str> = publisher.publish_with(|_| Err("camera stalled")).unwrap();
    assert_eq!(r, Err("camera stalled"));
    assert!(sub.try_receive().unwrap().is_none());
    assert_eq!(publisher.published(), 3);
}

#[test]
fn detections_wait_wakes_on_publish() {
    let (cfg, _dir) = common::isolated_ipc("det");
    let n = node(&cfg, "pub").unwrap();
    let p = DetectionsPublisher::create(&n, &cfg).unwrap();
    let cfg2 = cfg.clone();
    let t = std::thread::spawn(move || {
        let n = node(&cfg2, "sub").unwrap();
        let s = DetectionsSubscriber::open(&n, &cfg2).unwrap();
        let mut seen = Vec::new();
        while seen.len() < 2 {
            match s.receive_timeout(Duration::from_secs(5)).unwrap() {
                Some(d) => seen.push((d.frame_index, d.num_objects, d.objects()[0].track_id)),
                None => break,
            }
        }
        seen
    });
    std::thread::sleep(Duration::from_millis(200));
    for i in 0..2 {
        p.publish(|d| {
            d.frame_index = i;
            d.num_objects = 1;
            d.objects[0].track_id = 40 + i as u32;
        })
        .unwrap();
    }
    assert_eq!(t.join().unwrap(), vec![(0, 1, 40), (1, 1, 41)]);
}

#[test]
fn opening_a_service_nobody_offers_says_so() {
    let (cfg, _dir) = common::isolated_ipc("absent");
    let n = node(&cfg, "lonely").unwrap();
    match DetectionsSubscriber::open(&n, &cfg) {
        Err(IpcError::NotRunning { service }) => assert!(service.ends_with("/detections")),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("opened a service nobody created"),
    }
}

#[test]
fn labels_reach_late_subscribers_and_control_round_trips() {
    let (cfg, _dir) = common::isolated_ipc("ctl");
    let n = node(&cfg, "daemon").unwrap();
    let labels = LabelsPublisher::create(&n, &cfg).unwrap();
    labels
        .publish(&LabelTable::new(3, &["M20".into(), "F20_20_B".into()]))
        .unwrap();
    let server = ControlServer::create(&n, &cfg).unwrap();
    let cfg2 = cfg.clone();
    let t = std::thread::spawn(move || {
        let n = node(&cfg2, "client").unwrap();
        let l = LabelsSubscriber::open(&n, &cfg2).unwrap();
        let c = ControlClient::open(&n, &cfg2).unwrap();
        let reply = c
            .call(OP_SET, "segment.voxel_leaf=0.004", Duration::from_secs(5))
            .unwrap();
        let mut table = None;
        for _ in 0..100 {
            if let Some(t) = l.latest().unwrap() {
                table = Some(t);
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        (reply, table.map(|t| (t.version, t.names())))
    });
    let mut served = 0;
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while served == 0 && std::time::Instant::now() < deadline {
        labels.update_connections();
        served += server
            .serve(|op, text| {
                (
                    op == OP_SET && text == "segment.voxel_leaf=0.004",
                    9,
                    format!("applied {text}"),
                )
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    for _ in 0..20 {
        labels.update_connections();
        std::thread::sleep(Duration::from_millis(10));
    }
    let ((ok, version, text), table) = t.join().unwrap();
    assert!(ok);
    assert_eq!(version, 9);
    assert_eq!(text, "applied segment.voxel_leaf=0.004");
    assert_eq!(
        table,
        Some((3, vec!["M20".to_string(), "F20_20_B".to_string()]))
    );
}

#[test]
fn a_subscriber_sees_whether_its_publisher_is_there() {
    let (cfg, _dir) = common::isolated_ipc("liveness");
    let daemon = node(&cfg, "daemon").unwrap();
    let publisher = DetectionsPublisher::create(&daemon, &cfg).unwrap();
    let client = node(&cfg, "client").unwrap();
    let sub = DetectionsSubscriber::open(&client, &cfg).unwrap();
    assert_eq!(sub.publisher(), PublisherLiveness::Alive);
    // The publisher withdrawn (as a daemon that stops does): none, while the service stays.
    drop(publisher);
    drop(daemon);
    assert_eq!(sub.publisher(), PublisherLiveness::None);
    assert!(sub.try_receive().unwrap().is_none());
    // A new one on the same service: alive again. (A killed publisher, seen as dead:
    // tests/e2e/client_restart.rs.)
    let daemon = node(&cfg, "daemon2").unwrap();
    let _publisher = DetectionsPublisher::create(&daemon, &cfg).unwrap();
    assert_eq!(sub.publisher(), PublisherLiveness::Alive);
}

/// A client connected to a daemon still starting (detections and labels up, status not yet)
/// takes the status as soon as it is offered: `status()` used to wait for a retry half a
/// second after connecting (0.45 s on a fresh daemon).
#[test]
fn a_client_takes_the_status_as_soon_as_the_daemon_offers_it() {
    use xtiond_client::client::Client;
    let (cfg, _dir) = common::isolated_ipc("status-late");
    let n = node(&cfg, "daemon").unwrap();
    let _detections = DetectionsPublisher::create(&n, &cfg).unwrap();
    let _labels = LabelsPublisher::create(&n, &cfg).unwrap();
    let client = Client::builder(&cfg).connect().unwrap();
    let connected = std::time::Instant::now();
    let publisher = Supervisor::start(&cfg, 4242, Duration::ZERO);
    // Under the half second the retry came after (400 ms from connecting, and the client
    // opens the service within 10 ms of its creation).
    let left = Duration::from_millis(400).saturating_sub(connected.elapsed());
    let s = client.status(left);
    publisher.stop();
    assert_eq!(s.unwrap().pid, 4242, "after {:?}", connected.elapsed());
}

/// `xtiond status` right after a daemon starts: its detections are up, its status service
/// comes a moment later. `read_status` waits for it instead of saying no daemon runs; with no
/// daemon at all it says so at once.
#[test]
fn reading_the_status_of_a_starting_daemon_waits_for_its_status_service() {
    use xtiond_client::client::read_status;
    let (cfg, _dir) = common::isolated_ipc("status-starting");
    let n = node(&cfg, "reader").unwrap();
    // nothing up: no daemon, at once
    let t = std::time::Instant::now();
    let e = read_status(&n, &cfg, Duration::from_secs(3)).unwrap_err();
    assert!(matches!(e, IpcError::NotRunning { .. }), "{e}");
    assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
    // detections up, status 300 ms later
    let d = node(&cfg, "daemon").unwrap();
    let _detections = DetectionsPublisher::create(&d, &cfg).unwrap();
    let supervisor = Supervisor::start(&cfg, 4343, Duration::from_millis(300));
    let t = std::time::Instant::now();
    let s = read_status(&n, &cfg, Duration::from_secs(5));
    let waited = t.elapsed();
    supervisor.stop();
    assert_eq!(s.unwrap().pid, 4343);
    assert!(waited >= Duration::from_millis(250), "{waited:?}");
}

/// A daemon's supervisor thread as far as the status goes: after `delay`, a status service
/// publishing `pid` every 10 ms until stopped.
struct Supervisor {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

impl Supervisor {
    fn start(cfg: &xtiond_client::IpcConfig, pid: u32, delay: Duration) -> Supervisor {
        use xtiond_client::transport::status::{Status, StatusPublisher};
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (cfg, stopped) = (cfg.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            std::thread::sleep(delay);
            let n = node(&cfg, "supervisor").unwrap();
            let p = StatusPublisher::create(&n, &cfg).unwrap();
            let s = Status {
                pid,
                ..Status::default()
            };
            while !stopped.load(std::sync::atomic::Ordering::SeqCst) {
                p.publish(&s).unwrap();
                p.update_connections();
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        Supervisor { stop, thread }
    }

    fn stop(self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        self.thread.join().unwrap();
    }
}
