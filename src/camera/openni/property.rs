//! OpenNI2 properties, typed.
//!
//! OpenNI2 reads and writes a property through a `void*` and a byte count, and each property id
//! has one C type (`ONI_STREAM_PROPERTY_VIDEO_MODE` an `OniVideoMode`, `..._MIRRORING` an
//! `OniBool`, ...). Here every property is a [`Property`] constant that carries the type of its
//! value and what it belongs to ([`OfDevice`] or [`OfStream`]), and the buffer handed to
//! OpenNI2 is always that type's C representation: no caller can read a property into a buffer
//! of the wrong size or type, or ask a stream for a device property.
//!
//! ```no_run
//! use xtiond::camera::openni::{property, Context, OniError, SensorType, VideoMode};
//! let ctx = Context::get()?;
//! let device = ctx.open_device(Some("Dummy"))?;
//! let stream = device.create_stream(SensorType::Depth)?;
//! let mode: VideoMode = stream.get_property(property::stream::VIDEO_MODE)?;
//! device.set_property(property::device::PLAYBACK_SPEED, &0.0)?;
//! # Ok::<(), OniError>(())
//! ```
//!
//! A driver's own properties (the PS1080's `XN_MODULE_PROPERTY_*`) are not listed here:
//! [`Property::custom`] makes one, `unsafe` because only the caller can know its type.

use super::mode::VideoMode;
use super::{check, sys, OniError};
use std::ffi::{c_char, c_int, c_void};
use std::marker::PhantomData;

mod sealed {
    pub trait Sealed {}
}

/// What a property belongs to: [`OfDevice`] or [`OfStream`].
pub trait Owner: sealed::Sealed {}

/// Properties of a device (`ONI_DEVICE_PROPERTY_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OfDevice {}
/// Properties of a stream (`ONI_STREAM_PROPERTY_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OfStream {}

impl sealed::Sealed for OfDevice {}
impl sealed::Sealed for OfStream {}
impl Owner for OfDevice {}
impl Owner for OfStream {}

/// A type a property's value can have, and its C representation.
///
/// Sealed: the implementations are the C types OpenNI2's properties use (plain data, valid
/// for any bit pattern a driver writes).
pub trait Value: sealed::Sealed + Sized {
    /// The value as OpenNI2 stores it.
    #[doc(hidden)]
    type Raw: Copy;
    /// An all-zero `Raw` (the buffer before the driver writes it).
    #[doc(hidden)]
    fn zeroed() -> Self::Raw;
    /// The value of a `Raw` of which the driver wrote the first `len` bytes.
    #[doc(hidden)]
    fn from_raw(raw: &Self::Raw, len: usize) -> Self;
    /// The `Raw` to hand to OpenNI2.
    #[doc(hidden)]
    fn to_raw(&self) -> Self::Raw;
}

/// One property id with the type of its value.
pub struct Property<O: Owner, T: Value> {
    id: c_int,
    name: &'static str,
    _types: PhantomData<fn() -> (O, T)>,
}

impl<O: Owner, T: Value> Clone for Property<O, T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<O: Owner, T: Value> Copy for Property<O, T> {}

impl<O: Owner, T: Value> std::fmt::Debug for Property<O, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.name, self.id)
    }
}

impl<O: Owner, T: Value> Property<O, T> {
    const fn known(id: u32, name: &'static str) -> Self {
        Property {
            id: id as c_int,
            name,
            _types: PhantomData,
        }
    }

    /// A property this module does not list (a driver's own).
    ///
    /// # Safety
    /// The driver must read and write this property as exactly `T::Raw` (e.g. `c_int` for
    /// `i32`, `OniBool` for `bool`), and only on an `O`.
    pub const unsafe fn custom(id: i32, name: &'static str) -> Self {
        Property {
            id,
            name,
            _types: PhantomData,
        }
    }

    /// The OpenNI2 property id.
    pub fn id(&self) -> i32 {
        self.id
    }

    /// Its name (`VIDEO_MODE`), for messages.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// The error of a failed call on this property: OpenNI2's text, prefixed with the name.
    fn failed(&self, mut e: OniError) -> OniError {
        e.message = if e.message.is_empty() {
            self.name.to_string()
        } else {
            format!("{}: {}", self.name, e.message)
        };
        e
    }

    /// Read the property with `get(id, data, size)` (`oniDeviceGetProperty` or
    /// `oniStreamGetProperty` on the owner's handle), into a buffer of exactly `T::Raw`.
    pub(super) fn read(
        &self,
        call: &'static str,
        get: impl FnOnce(c_int, *mut c_void, *mut c_int) -> sys::OniStatus,
    ) -> Result<T, OniError> {
        let mut raw = T::zeroed();
        let cap = std::mem::size_of::<T::Raw>();
        let mut size = cap as c_int;
        check(
            call,
            get(self.id, (&mut raw as *mut T::Raw).cast(), &mut size),
        )
        .map_err(|e| self.failed(e))?;
        Ok(T::from_raw(&raw, (size.max(0) as usize).min(cap)))
    }

    /// Write the property with `set(id, data, size)` (`oniDeviceSetProperty` or
    /// `oniStreamSetProperty` on the owner's handle) from a `T::Raw`.
    pub(super) fn write(
        &self,
        call: &'static str,
        value: &T,
        set: impl FnOnce(c_int, *const c_void, c_int) -> sys::OniStatus,
    ) -> Result<(), OniError> {
        let raw = value.to_raw();
        let size = std::mem::size_of::<T::Raw>() as c_int;
        check(call, set(self.id, (&raw as *const T::Raw).cast(), size)).map_err(|e| self.failed(e))
    }
}

/// Depth-to-colour registration (`OniImageRegistrationMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageRegistration {
    Off,
    DepthToColor,
}

/// A stream's cropping window (`OniCropping`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cropping {
    pub enabled: bool,
    pub origin_x: i32,
    pub origin_y: i32,
    pub width: i32,
    pub height: i32,
}

/// Longest text property read (serial numbers, firmware versions), bytes with the NUL.
const TEXT_LEN: usize = 256;

impl sealed::Sealed for i32 {}
impl Value for i32 {
    type Raw = c_int;
    fn zeroed() -> c_int {
        0
    }
    fn from_raw(raw: &c_int, _: usize) -> i32 {
        *raw
    }
    fn to_raw(&self) -> c_int {
        *self
    }
}

impl sealed::Sealed for f32 {}
impl Value for f32 {
    type Raw = f32;
    fn zeroed() -> f32 {
        0.0
    }
    fn from_raw(raw: &f32, _: usize) -> f32 {
        *raw
    }
    fn to_raw(&self) -> f32 {
        *self
    }
}

impl sealed::Sealed for bool {}
impl Value for bool {
    type Raw = sys::OniBool;
    fn zeroed() -> sys::OniBool {
        0
    }
    fn from_raw(raw: &sys::OniBool, _: usize) -> bool {
        *raw != 0
    }
    fn to_raw(&self) -> sys::OniBool {
        *self as sys::OniBool
    }
}

impl sealed::Sealed for VideoMode {}
impl Value for VideoMode {
    type Raw = sys::OniVideoMode;
    fn zeroed() -> sys::OniVideoMode {
        sys::OniVideoMode {
            pixelFormat: 0,
            resolutionX: 0,
            resolutionY: 0,
            fps: 0,
        }
    }
    fn from_raw(raw: &sys::OniVideoMode, _: usize) -> VideoMode {
        VideoMode::from_raw(raw)
    }
    fn to_raw(&self) -> sys::OniVideoMode {
        self.raw()
    }
}

impl sealed::Sealed for ImageRegistration {}
impl Value for ImageRegistration {
    type Raw = sys::OniImageRegistrationMode;
    fn zeroed() -> sys::OniImageRegistrationMode {
        sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_OFF
    }
    fn from_raw(raw: &sys::OniImageRegistrationMode, _: usize) -> ImageRegistration {
        if *raw == sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR {
            ImageRegistration::DepthToColor
        } else {
            ImageRegistration::Off
        }
    }
    fn to_raw(&self) -> sys::OniImageRegistrationMode {
        match self {
            ImageRegistration::Off => sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_OFF,
            ImageRegistration::DepthToColor => {
                sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR
            }
        }
    }
}

impl sealed::Sealed for Cropping {}
impl Value for Cropping {
    type Raw = sys::OniCropping;
    fn zeroed() -> sys::OniCropping {
        sys::OniCropping::default()
    }
    fn from_raw(r: &sys::OniCropping, _: usize) -> Cropping {
        Cropping {
            enabled: r.enabled != 0,
            origin_x: r.originX,
            origin_y: r.originY,
            width: r.width,
            height: r.height,
        }
    }
    fn to_raw(&self) -> sys::OniCropping {
        sys::OniCropping {
            enabled: self.enabled as c_int,
            originX: self.origin_x,
            originY: self.origin_y,
            width: self.width,
            height: self.height,
        }
    }
}

/// Text (NUL-terminated in a buffer of [`TEXT_LEN`] bytes; what the driver wrote, up to the
/// first NUL).
impl sealed::Sealed for String {}
impl Value for String {
    type Raw = [c_char; TEXT_LEN];
    fn zeroed() -> [c_char; TEXT_LEN] {
        [0; TEXT_LEN]
    }
    fn from_raw(raw: &[c_char; TEXT_LEN], len: usize) -> String {
        super::cstr_field(&raw[..len])
    }
    fn to_raw(&self) -> [c_char; TEXT_LEN] {
        let mut out = [0; TEXT_LEN];
        for (o, &b) in out
            .iter_mut()
            .zip(self.as_bytes().iter().take(TEXT_LEN - 1))
        {
            *o = b as c_char;
        }
        out
    }
}

/// The typed property methods of a handle owner (`Device`, `Stream`): `is_property_supported`,
/// `set_property` and `get_property` over OpenNI2's three calls for that owner, written once for
/// both. The third argument is the receiver of `set_property`, `(&self)` or `(&mut self)`; then
/// the names of the `is supported`, `set` and `get` calls. The type the methods are for must
/// have `fn h(&self)` returning its open handle.
macro_rules! property_methods {
    ($owner:ty, $what:literal, (&self), $($calls:ident),+) => {
        property_methods!(@ $owner, $what, [], $($calls),+);
    };
    ($owner:ty, $what:literal, (&mut self), $($calls:ident),+) => {
        property_methods!(@ $owner, $what, [mut], $($calls),+);
    };
    (@ $owner:ty, $what:literal, [$($set_mut:tt)?], $is_supported:ident, $set:ident, $get:ident) => {
        #[doc = concat!("Whether the driver supports a ", $what, " property.")]
        pub fn is_property_supported<T: Value>(&self, p: Property<$owner, T>) -> bool {
            // SAFETY: `self.h()` is this owner's open handle.
            unsafe { sys::$is_supported(self.h(), p.id()) != 0 }
        }

        #[doc = concat!("Set a ", $what, " property (the value's type is the property's).")]
        pub fn set_property<T: Value>(
            &$($set_mut)? self,
            p: Property<$owner, T>,
            value: &T,
        ) -> Result<(), OniError> {
            p.write(stringify!($set), value, |id, data, size| {
                // SAFETY: `self.h()` is this owner's open handle; `data` points to `size`
                // readable bytes of the property's own C type for the call (`Property::write`).
                unsafe { sys::$set(self.h(), id, data, size) }
            })
        }

        #[doc = concat!("Read a ", $what, " property into a value of its own type.")]
        pub fn get_property<T: Value>(&self, p: Property<$owner, T>) -> Result<T, OniError> {
            p.read(stringify!($get), |id, data, size| {
                // SAFETY: `self.h()` is this owner's open handle; `data` has `*size` writable
                // bytes, a buffer of the property's own C type (`Property::read`); OpenNI2
                // writes at most that many.
                unsafe { sys::$get(self.h(), id, data, size) }
            })
        }
    };
}
pub(super) use property_methods;

/// `NAME: Type = SYS_ID` lines as `pub const NAME: Property<Owner, Type>` constants named by
/// their `NAME` (doc comments carried over).
macro_rules! properties {
    ($owner:ty; $($(#[$doc:meta])* $name:ident: $t:ty = $id:ident;)*) => {
        $($(#[$doc])* pub const $name: Property<$owner, $t> =
            Property::known(sys::$id, stringify!($name));)*
    };
}

/// Device properties (`ONI_DEVICE_PROPERTY_*`).
pub mod device {
    use super::{sys, ImageRegistration, OfDevice, Property};

    properties! { OfDevice;
        FIRMWARE_VERSION: String = ONI_DEVICE_PROPERTY_FIRMWARE_VERSION;
        HARDWARE_VERSION: i32 = ONI_DEVICE_PROPERTY_HARDWARE_VERSION;
        SERIAL_NUMBER: String = ONI_DEVICE_PROPERTY_SERIAL_NUMBER;
        ERROR_STATE: i32 = ONI_DEVICE_PROPERTY_ERROR_STATE;
        IMAGE_REGISTRATION: ImageRegistration = ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION;
        /// File playback: 1.0 real time, 0.0 as fast as the reader goes, -1.0 manual.
        PLAYBACK_SPEED: f32 = ONI_DEVICE_PROPERTY_PLAYBACK_SPEED;
        /// File playback: start again at the end.
        PLAYBACK_REPEAT_ENABLED: bool = ONI_DEVICE_PROPERTY_PLAYBACK_REPEAT_ENABLED;
    }
}

/// Stream properties (`ONI_STREAM_PROPERTY_*`).
pub mod stream {
    use super::{sys, Cropping, OfStream, Property, VideoMode};

    properties! { OfStream;
        CROPPING: Cropping = ONI_STREAM_PROPERTY_CROPPING;
        /// Radians.
        HORIZONTAL_FOV: f32 = ONI_STREAM_PROPERTY_HORIZONTAL_FOV;
        /// Radians.
        VERTICAL_FOV: f32 = ONI_STREAM_PROPERTY_VERTICAL_FOV;
        VIDEO_MODE: VideoMode = ONI_STREAM_PROPERTY_VIDEO_MODE;
        MAX_VALUE: i32 = ONI_STREAM_PROPERTY_MAX_VALUE;
        MIN_VALUE: i32 = ONI_STREAM_PROPERTY_MIN_VALUE;
        STRIDE: i32 = ONI_STREAM_PROPERTY_STRIDE;
        MIRRORING: bool = ONI_STREAM_PROPERTY_MIRRORING;
        NUMBER_OF_FRAMES: i32 = ONI_STREAM_PROPERTY_NUMBER_OF_FRAMES;
        AUTO_WHITE_BALANCE: bool = ONI_STREAM_PROPERTY_AUTO_WHITE_BALANCE;
        AUTO_EXPOSURE: bool = ONI_STREAM_PROPERTY_AUTO_EXPOSURE;
        EXPOSURE: i32 = ONI_STREAM_PROPERTY_EXPOSURE;
        GAIN: i32 = ONI_STREAM_PROPERTY_GAIN;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_through_their_c_types() {
        let m = VideoMode {
            format: super::super::PixelFormat::Depth1Mm,
            width: 320,
            height: 240,
            fps: 30,
        };
        assert_eq!(<VideoMode as Value>::from_raw(&m.to_raw(), 16), m);
        assert!(bool::from_raw(&true.to_raw(), 4));
        assert_eq!(
            ImageRegistration::from_raw(&ImageRegistration::DepthToColor.to_raw(), 4),
            ImageRegistration::DepthToColor
        );
        let c = Cropping {
            enabled: true,
            origin_x: 1,
            origin_y: 2,
            width: 3,
            height: 4,
        };
        assert_eq!(Cropping::from_raw(&c.to_raw(), 20), c);
        // Text: up to the first NUL, and never past what the driver wrote.
        let raw = "1207240044".to_string().to_raw();
        assert_eq!(String::from_raw(&raw, TEXT_LEN), "1207240044");
        assert_eq!(String::from_raw(&raw, 4), "1207");
        assert_eq!(String::from_raw(&raw, 0), "");
    }

    #[test]
    fn each_buffer_is_its_property_types_size() {
        // What OpenNI2's headers declare for these ids.
        assert_eq!(
            std::mem::size_of::<<VideoMode as Value>::Raw>(),
            std::mem::size_of::<sys::OniVideoMode>()
        );
        assert_eq!(std::mem::size_of::<<bool as Value>::Raw>(), 4);
        assert_eq!(std::mem::size_of::<<f32 as Value>::Raw>(), 4);
        assert_eq!(std::mem::size_of::<<Cropping as Value>::Raw>(), 20);
        let p = stream::VIDEO_MODE;
        let mut seen = 0;
        let v = p
            .read("oniStreamGetProperty", |id, _data, size| {
                // SAFETY: not called into OpenNI2; the size pointer is a live local.
                seen = unsafe { *size };
                assert_eq!(id, sys::ONI_STREAM_PROPERTY_VIDEO_MODE as c_int);
                sys::OniStatus_ONI_STATUS_OK
            })
            .unwrap();
        assert_eq!(seen as usize, std::mem::size_of::<sys::OniVideoMode>());
        assert_eq!(v.width, 0);
        let e = device::PLAYBACK_SPEED
            .write("oniDeviceSetProperty", &1.0, |_, _, size| {
                assert_eq!(size, 4);
                sys::OniStatus_ONI_STATUS_NOT_SUPPORTED
            })
            .unwrap_err();
        assert!(e.is_unsupported());
        assert!(e.to_string().contains("PLAYBACK_SPEED"), "{e}");
    }
}
