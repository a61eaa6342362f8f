//! The detections layout is versioned (its iceoryx2 type name `xtiond::Detections.v2`, and the
//! `layout` field): a client built for the previous layout cannot open a new daemon's service
//! (iceoryx2 refuses the type), and this client, meeting a daemon of another layout, gets
//! `IpcError::Incompatible` saying so; never a message read with the wrong layout.

use crate::common;
use iceoryx2::prelude::*;
use xtiond_client::client::Client;
use xtiond_client::transport::detections::{
    Detections, DetectionsPublisher, DetectionsSubscriber, LAYOUT_VERSION, TYPE_NAME,
};
use xtiond_client::transport::{node, service_name, IpcError};

/// The first layout's message as an old client declared it (4936 bytes, type name without a
/// version): only its name and size matter to iceoryx2.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("xtiond::Detections")]
struct DetectionsV1 {
    bytes: [u64; 4936 / 8],
}

/// The detections service opened (or created) as the daemon and its clients do, with payload T.
fn open_as<T: std::fmt::Debug + ZeroCopySend + 'static>(
    n: &Node<ipc::Service>,
    cfg: &xtiond_client::IpcConfig,
    create: bool,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    String,
> {
    let b = n
        .service_builder(&service_name(cfg, "detections").unwrap())
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(64)
        .history_size(1)
        .max_subscribers(cfg.max_subscribers)
        .max_publishers(1);
    if create {
        b.open_or_create().map_err(|e| format!("{e:?}"))
    } else {
        b.open().map_err(|e| format!("{e:?}"))
    }
}

#[test]
fn the_type_name_carries_the_layout_version() {
    // SAFETY: type_name only returns the derive's string.
    let name = unsafe { <Detections as ZeroCopySend>::type_name() };
    assert_eq!(name, TYPE_NAME);
    assert!(name.ends_with(&format!(".v{LAYOUT_VERSION}")), "{name}");
    assert_eq!(Detections::default().layout, LAYOUT_VERSION);
}

#[test]
fn an_old_client_cannot_open_a_new_daemons_detections() {
    let (cfg, _dir) = common::isolated_ipc("layout-old-client");
    let daemon = node(&cfg, "daemon").unwrap();
    let publisher = DetectionsPublisher::create(&daemon, &cfg).unwrap();
    publisher.publish(|d| d.num_objects = 0).unwrap();
    let client = node(&cfg, "old-client").unwrap();
    let e = open_as::<DetectionsV1>(&client, &cfg, false).unwrap_err();
    assert!(e.contains("IncompatibleTypes"), "{e}");
    // A client of this layout opens it.
    DetectionsSubscriber::open(&client, &cfg).unwrap();
}

#[test]
fn this_client_meeting_another_layout_says_so() {
    let (cfg, _dir) = common::isolated_ipc("layout-old-daemon");
    let old = node(&cfg, "old-daemon").unwrap();
    let _service = open_as::<DetectionsV1>(&old, &cfg, true).unwrap();
    // Its other services are those of this release.
    let _labels = xtiond_client::transport::labels::LabelsPublisher::create(&old, &cfg).unwrap();
    let n = node(&cfg, "client").unwrap();
    let e = DetectionsSubscriber::open(&n, &cfg)
        .err()
        .expect("opening another layout must fail");
    match &e {
        IpcError::Incompatible {
            service, expected, ..
        } => {
            assert!(service.ends_with("/detections"), "{service}");
            assert_eq!(expected, TYPE_NAME);
        }
        other => panic!("not Incompatible: {other:?}"),
    }
    let text = e.to_string();
    assert!(
        text.contains("another message layout") && text.contains("xtiond::Detections.v2"),
        "{text}"
    );
    // The whole client refuses the same way (not "no daemon", not a timeout).
    let e = Client::builder(&cfg)
        .wait_for_daemon(std::time::Duration::from_secs(2))
        .connect()
        .err()
        .expect("connect must fail");
    assert!(matches!(e, IpcError::Incompatible { .. }), "{e:?}");
}
