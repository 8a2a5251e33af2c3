//! The one place that names a burn backend.

use burn::tensor::Device;

/// The CPU device the policy computes on: flex by default, ndarray with feature `ndarray`.
#[cfg(feature = "ndarray")]
#[allow(deprecated)] // burn marks ndarray deprecated; it stays selectable for comparison.
pub(crate) fn device() -> Device {
    Device::ndarray()
}

/// The CPU device the policy computes on: flex by default, ndarray with feature `ndarray`.
#[cfg(all(feature = "flex", not(feature = "ndarray")))]
pub(crate) fn device() -> Device {
    Device::flex()
}

#[cfg(not(any(feature = "flex", feature = "ndarray")))]
compile_error!("enable one backend feature of `policy`: `flex` (default) or `ndarray`");

/// The same device with autodiff, for the learner.
pub(crate) fn autodiff_device() -> Device {
    device().autodiff()
}
