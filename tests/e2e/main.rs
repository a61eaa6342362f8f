//! End-to-end tests: OpenNI2's Dummy device through our bindings, the daemon's threads and services over real iceoryx2, the `xtiond` binary, the systemd units, the C header, the Python client, the ROS 2 bridge read by Cyclone DDS and the operator page in a browser; in one test binary.

#[path = "../common/mod.rs"]
mod common;

mod bench_segment;
mod bench_soak;
mod c_client;
mod c_header;
mod calibrate;
mod capture;
mod cli_get;
mod client_crate;
mod client_restart;
mod daemon_faults;
mod daemon_pipeline;
mod daemon_process;
mod daemon_robustness;
mod daemon_signals;
mod error_lines;
mod eval_scenes;
mod frame_hoarders;
mod hostile_inputs;
mod hostile_page;
mod hostile_params;
mod ipc_state;
mod ipc_transport;
mod layout_version;
mod machine_limits;
mod model_files;
mod python_client;
mod ros2_bridge;
mod ros2_fields;
mod slow_changes;
mod smoke;
mod snapshot;
mod systemd_notify;
mod systemd_unit;
mod ui_browser;
mod ui_page;
