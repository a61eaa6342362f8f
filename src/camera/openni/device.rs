//! An open OpenNI2 device ([`Device`]) and what OpenNI2 says about it ([`DeviceInfo`]).

use super::mode::{modes_of, SensorType, VideoMode};
use super::property::{self, property_methods, ImageRegistration, OfDevice, Property, Value};
use super::{check, context::Context, cstr_field, status, sys, OniError};
use std::cell::Cell;
use std::ffi::{c_int, CString};
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

/// What OpenNI2 says about a device.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DeviceInfo {
    pub uri: String,
    pub name: String,
    pub vendor: String,
    pub usb_vendor_id: u16,
    pub usb_product_id: u16,
}

/// Listing and opening devices: methods of [`Context`] defined beside what they return.
impl Context {
    /// The devices OpenNI2's drivers currently know (`oniGetDeviceList`). Note that the
    /// `Dummy` test device is not listed; it opens by URI.
    pub fn devices(self: &Arc<Self>) -> Result<Vec<DeviceInfo>, OniError> {
        let mut list: *mut sys::OniDeviceInfo = std::ptr::null_mut();
        let mut n: c_int = 0;
        // SAFETY: out-pointers to locals; OpenNI2 allocates the array, released below.
        check("oniGetDeviceList", unsafe {
            sys::oniGetDeviceList(&mut list, &mut n)
        })?;
        let mut out = Vec::with_capacity(n.max(0) as usize);
        if !list.is_null() {
            for i in 0..n.max(0) as usize {
                // SAFETY: OpenNI2 returned an array of `n` device infos at `list`.
                let info = unsafe { &*list.add(i) };
                out.push(DeviceInfo::from_raw(info));
            }
            // SAFETY: `list` came from oniGetDeviceList and is released exactly once.
            unsafe { sys::oniReleaseDeviceList(list) };
        }
        Ok(out)
    }

    /// Open a device: `None` (or `Some("")`) opens the first device, otherwise an OpenNI2 URI
    /// (`Dummy`, a USB URI) or the path of an `.oni` file (played by OpenNI2's file driver).
    pub fn open_device(self: &Arc<Self>, uri: Option<&str>) -> Result<Device, OniError> {
        Device::open(self, uri)
    }
}

impl DeviceInfo {
    pub(super) fn from_raw(i: &sys::OniDeviceInfo) -> Self {
        DeviceInfo {
            uri: cstr_field(&i.uri),
            name: cstr_field(&i.name),
            vendor: cstr_field(&i.vendor),
            usb_vendor_id: i.usbVendorId,
            usb_product_id: i.usbProductId,
        }
    }
}

/// Owns an open `OniDeviceHandle`; closes it when the last device/stream user is gone.
pub(super) struct DeviceHandle {
    pub(super) handle: sys::OniDeviceHandle,
    _ctx: Arc<Context>,
}

// SAFETY: the handle is an opaque pointer to an object inside OpenNI2, whose C API may be
// called from any thread. `DeviceHandle` itself offers nothing but the pointer; all calls go
// through `Device`/`Stream`, which are `Send` but not `Sync` (one thread at a time).
unsafe impl Send for DeviceHandle {}
// SAFETY: shared references to a DeviceHandle only read the pointer value (see above).
unsafe impl Sync for DeviceHandle {}

impl Drop for DeviceHandle {
    fn drop(&mut self) {
        // SAFETY: opened by oniDeviceOpen and closed exactly once; all streams of this device
        // hold an Arc<DeviceHandle> and are destroyed before this runs.
        let st = unsafe { sys::oniDeviceClose(self.handle) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            tracing::warn!(error = %OniError::last("oniDeviceClose", st), "closing device");
        }
    }
}

/// An open OpenNI2 device.
pub struct Device {
    pub(super) dev: Arc<DeviceHandle>,
    info: DeviceInfo,
    _not_sync: PhantomData<Cell<()>>,
}

impl std::fmt::Debug for Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Device").field("info", &self.info).finish()
    }
}

impl Device {
    /// Open a device (see [`Context::open_device`]).
    pub fn open(ctx: &Arc<Context>, uri: Option<&str>) -> Result<Device, OniError> {
        let uri = uri.filter(|u| !u.is_empty());
        let c_uri = match uri {
            Some(u) => Some(CString::new(u).map_err(|_| {
                OniError::own(
                    "oniDeviceOpen",
                    status::BAD_PARAMETER,
                    "URI contains a NUL byte",
                )
            })?),
            None => None,
        };
        if let Some(u) = uri {
            let p = Path::new(u);
            if u.ends_with(".oni") && !p.is_file() {
                return Err(OniError::own(
                    "oniDeviceOpen",
                    status::NO_DEVICE,
                    format!("recording file '{u}' does not exist"),
                ));
            }
        }
        let mut handle: sys::OniDeviceHandle = std::ptr::null_mut();
        let uri_ptr = c_uri.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
        // SAFETY: `uri_ptr` is null (ANY_DEVICE) or a NUL-terminated string alive for the call;
        // `handle` is an out-pointer to a local.
        let st = unsafe { sys::oniDeviceOpen(uri_ptr, &mut handle) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            let mut e = OniError::last("oniDeviceOpen", st);
            if e.message.is_empty() {
                let what = uri.map_or("the first device".to_string(), |u| format!("'{u}'"));
                e.message = format!("cannot open {what}");
            }
            if !handle.is_null() {
                // OpenNI2 allocates the handle before the driver's open can fail.
                // SAFETY: the handle came from oniDeviceOpen; close it once.
                unsafe { sys::oniDeviceClose(handle) };
            }
            return Err(e);
        }
        let dev = Arc::new(DeviceHandle {
            handle,
            _ctx: ctx.clone(),
        });
        let mut raw = sys::OniDeviceInfo::default();
        // SAFETY: valid open handle; `raw` is an out-pointer to a local.
        check("oniDeviceGetInfo", unsafe {
            sys::oniDeviceGetInfo(handle, &mut raw)
        })?;
        let info = DeviceInfo::from_raw(&raw);
        tracing::debug!(uri = %info.uri, name = %info.name, vendor = %info.vendor, "device opened");
        Ok(Device {
            dev,
            info,
            _not_sync: PhantomData,
        })
    }

    pub(super) fn h(&self) -> sys::OniDeviceHandle {
        self.dev.handle
    }

    /// What OpenNI2 says about this device.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// Whether the device has this sensor.
    pub fn has_sensor(&self, sensor: SensorType) -> bool {
        // SAFETY: valid open handle; the returned pointer is only compared with null.
        !unsafe { sys::oniDeviceGetSensorInfo(self.h(), sensor.raw()) }.is_null()
    }

    /// The video modes the device offers for a sensor (empty if it has no such sensor).
    pub fn video_modes(&self, sensor: SensorType) -> Vec<VideoMode> {
        // SAFETY: valid open handle; the sensor info belongs to the device and stays valid
        // while it is open; we copy the modes out.
        unsafe { modes_of(sys::oniDeviceGetSensorInfo(self.h(), sensor.raw())) }
    }

    /// Whether the device supports depth-to-colour registration.
    pub fn supports_registration(&self) -> bool {
        // SAFETY: valid open handle.
        unsafe {
            sys::oniDeviceIsImageRegistrationModeSupported(
                self.h(),
                sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR,
            ) != 0
        }
    }

    /// Turn depth-to-colour registration on or off (`ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION`).
    pub fn set_registration(&self, on: bool) -> Result<(), OniError> {
        let mode = if on {
            ImageRegistration::DepthToColor
        } else {
            ImageRegistration::Off
        };
        self.set_property(property::device::IMAGE_REGISTRATION, &mode)
    }

    /// The current registration mode, if the driver reports it.
    pub fn registration(&self) -> Option<bool> {
        self.get_property(property::device::IMAGE_REGISTRATION)
            .ok()
            .map(|m| m == ImageRegistration::DepthToColor)
    }

    /// Hardware/driver depth-colour frame sync (`oniDeviceEnableDepthColorSync`).
    pub fn enable_depth_color_sync(&self) -> Result<(), OniError> {
        // SAFETY: valid open handle.
        check("oniDeviceEnableDepthColorSync", unsafe {
            sys::oniDeviceEnableDepthColorSync(self.h())
        })
    }

    /// Whether depth-colour sync is on.
    pub fn depth_color_sync(&self) -> bool {
        // SAFETY: valid open handle.
        unsafe { sys::oniDeviceGetDepthColorSyncEnabled(self.h()) != 0 }
    }

    /// Whether this device is a file played by OpenNI2's file driver (it has the playback
    /// speed property).
    pub fn is_file(&self) -> bool {
        self.is_property_supported(property::device::PLAYBACK_SPEED)
    }

    /// File playback speed: 1.0 real time, 0.0 as fast as possible (the reader's pace),
    /// -1.0 manual.
    pub fn set_playback_speed(&self, speed: f32) -> Result<(), OniError> {
        self.set_property(property::device::PLAYBACK_SPEED, &speed)
    }

    /// File playback: start again at the end.
    pub fn set_playback_repeat(&self, on: bool) -> Result<(), OniError> {
        self.set_property(property::device::PLAYBACK_REPEAT_ENABLED, &on)
    }

    /// The device's serial number, if it reports one.
    pub fn serial_number(&self) -> Option<String> {
        self.get_property(property::device::SERIAL_NUMBER).ok()
    }

    property_methods!(
        OfDevice,
        "device",
        (&self),
        oniDeviceIsPropertySupported,
        oniDeviceSetProperty,
        oniDeviceGetProperty
    );
}
