//! The daemon on OpenNI2's own `Dummy` device (Debian's libopenni2 test driver), through our
//! bindings: frames reach shared memory with the driver's sizes and a raw-frame subscriber reads
//! them in place; every frame is processed or counted.

use crate::common;

use std::time::Duration;
use xtiond::config::Config;

use xtiond_client::transport::frames::FrameSubscriber;

#[test]
fn dummy_device_frames_flow_through_the_daemon() {
    let _openni = common::openni_lock();
    let (ipc, _dir) = common::isolated_ipc("dummy");
    let mut cfg = Config {
        ipc: ipc.clone(),
        ..Config::default()
    };
    cfg.camera.uri = "Dummy".into();
    let daemon = common::start_for(cfg, 30);
    let sub = FrameSubscriber::open(&ipc, "raw-reader").unwrap();
    let mut seen = Vec::new();
    while seen.len() < 5 {
        match sub.receive_timeout(Duration::from_secs(10)).unwrap() {
            Some(s) => {
                let h = s.payload().header;
                seen.push((
                    h.depth_width,
                    h.depth_height,
                    h.color_width,
                    h.color_height,
                    h.device_timestamp_us,
                    h.copies,
                ));
            }
            None => panic!("no raw frame from the Dummy device within 10 s"),
        }
    }
    for s in &seen {
        assert_eq!((s.0, s.1, s.2, s.3), (320, 240, 320, 240), "{seen:?}");
        assert!(s.5 <= 1, "at most one copy driver → shared memory");
    }
    assert!(
        seen.windows(2).all(|w| w[1].4 > w[0].4),
        "device timestamps increase: {seen:?}"
    );
    common::drained_report(daemon, 20, "daemon did not finish", 30);
}
