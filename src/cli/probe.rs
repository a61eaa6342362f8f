//! `xtiond probe`: open a camera, read N frame pairs, report what came.
use anyhow::Context as _;
use std::time::Instant;
use xtiond_client::frame::{flags, RawFrame};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub camera: super::args::TakeArgs,
    /// Print one JSON object instead of a human-readable summary.
    #[arg(long)]
    pub json: bool,
    /// List the devices OpenNI2 sees (`oniGetDeviceList`; the `Dummy` device is never
    /// listed) instead of probing one.
    #[arg(long)]
    pub list: bool,
}

fn list(json: bool) -> anyhow::Result<()> {
    let ctx = xtiond::camera::openni::Context::get().context("initialising OpenNI2")?;
    let devices = ctx.devices().context("listing OpenNI2 devices")?;
    if json {
        println!("{}", serde_json::to_string(&devices)?);
    } else if devices.is_empty() {
        println!(
            "no OpenNI2 devices connected (the Dummy test device opens by URI: --device Dummy)"
        );
    } else {
        for d in &devices {
            println!(
                "{}  {} {}  usb {:04x}:{:04x}",
                d.uri, d.vendor, d.name, d.usb_vendor_id, d.usb_product_id
            );
        }
    }
    Ok(())
}

/// What a probe saw (also the `--json` output).
#[derive(Debug, serde::Serialize)]
pub struct Report {
    pub frames: u64,
    pub depth: Size,
    pub color: Size,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    pub monotonic: bool,
}

#[derive(Debug, serde::Serialize)]
pub struct Size {
    pub width: u32,
    pub height: u32,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.list {
        return list(a.json);
    }
    let (device, take) = (&a.camera.device, &a.camera.take);
    let frames = take.count()?;
    // Recordings: as fast as we read, once through.
    let cfg = a.camera.camera_config(false);
    let started = Instant::now();
    let mut cam = super::args::open_camera(&cfg)?;
    let info = cam.info().clone();
    let mut frame = RawFrame::boxed_zeroed();
    let (mut n, mut first, mut last, mut monotonic) = (0u64, 0u64, 0u64, true);
    let (mut dsize, mut csize) = (
        Size {
            width: 0,
            height: 0,
        },
        Size {
            width: 0,
            height: 0,
        },
    );
    let mut registered = true;
    while n < frames && take.grab(&mut *cam, &mut frame, n)? {
        let h = &frame.header;
        if n == 0 {
            first = h.device_timestamp_us;
        } else if h.device_timestamp_us <= last {
            monotonic = false;
        }
        last = h.device_timestamp_us;
        dsize = Size {
            width: h.depth_width,
            height: h.depth_height,
        };
        csize = if h.flags & flags::HAS_COLOR != 0 {
            Size {
                width: h.color_width,
                height: h.color_height,
            }
        } else {
            Size {
                width: 0,
                height: 0,
            }
        };
        registered &= h.flags & flags::REGISTERED != 0;
        n += 1;
    }
    anyhow::ensure!(n > 0, "camera '{}' delivered no frames", device.uri());
    let report = Report {
        frames: n,
        depth: dsize,
        color: csize,
        first_timestamp_us: first,
        last_timestamp_us: last,
        monotonic,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let secs = started.elapsed().as_secs_f64();
        println!(
            "device:      {} ({})",
            info.name,
            if info.uri.is_empty() {
                "first device"
            } else {
                &info.uri
            }
        );
        if !info.serial.is_empty() {
            println!(
                "serial:      {} (camera.serial, xtiond@SERIAL.service)",
                info.serial
            );
        }
        println!("frames:      {n} in {secs:.2} s");
        println!(
            "depth:       {}x{}",
            report.depth.width, report.depth.height
        );
        println!(
            "colour:      {}x{}",
            report.color.width, report.color.height
        );
        println!("registered:  {}", if registered { "yes" } else { "no" });
        println!(
            "intrinsics:  fx {:.1} fy {:.1} cx {:.1} cy {:.1}",
            info.intrinsics.fx, info.intrinsics.fy, info.intrinsics.cx, info.intrinsics.cy
        );
        println!(
            "timestamps:  {} .. {} us ({})",
            first,
            last,
            if monotonic {
                "monotonic"
            } else {
                "NOT monotonic"
            }
        );
    }
    Ok(())
}
