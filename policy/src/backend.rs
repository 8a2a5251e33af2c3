//! The one place that names a burn backend: the CPU one (flex, or ndarray with feature
//! `ndarray`) that the actors infer on and the learner trains on by default, and the devices
//! a learner may train on instead (`learner.device`: wgpu, CUDA), each behind its feature.

use std::fmt;

use burn::tensor::{Device, Tensor};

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

/// Whether tensors on `device` live in host memory, where the hand-written kernels read them
/// in place ([`crate::gru_kernel`], [`crate::attention_kernel`]); elsewhere the same equations
/// run composed ([`crate::composed`]). Autodiff does not change the answer.
pub(crate) fn on_host(device: &Device) -> bool {
    *device == self::device()
}

/// Where the learner's training step runs (`learner.device`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ComputeDevice {
    /// The CPU backend, as the actors.
    Cpu,
    /// burn's wgpu runtime: Vulkan, Metal or DX12 (feature `wgpu`).
    Wgpu,
    /// burn's CUDA runtime, the first GPU (feature `cuda`).
    Cuda,
}

/// A device that was asked for and cannot be used; the message names it and the fix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DeviceError(String);

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DeviceError {}

/// An opened device, checked by running an operation on it.
#[derive(Clone, Debug)]
pub struct OpenedDevice {
    pub(crate) device: Device,
    /// What it is, for logs: the backend and, for a GPU, the part's name.
    pub name: String,
}

impl ComputeDevice {
    /// The config's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            ComputeDevice::Cpu => "cpu",
            ComputeDevice::Wgpu => "wgpu",
            ComputeDevice::Cuda => "cuda",
        }
    }

    /// Opens the device and runs a reduction on it, so that a missing driver or adapter is
    /// found here, as one error, and never a panic in the middle of a run; there is no
    /// fall-back to the CPU.
    pub fn open(self) -> Result<OpenedDevice, DeviceError> {
        let device = match self {
            ComputeDevice::Cpu => {
                return Ok(OpenedDevice {
                    device: device(),
                    name: "cpu".into(),
                });
            }
            ComputeDevice::Wgpu => open_wgpu()?,
            ComputeDevice::Cuda => open_cuda()?,
        };
        let probe = device.clone();
        let reduced = quietly(move || Tensor::<1>::ones([64], &probe).sum().into_scalar::<f32>());
        match reduced {
            Ok(64.0) => Ok(OpenedDevice {
                name: format!("{} ({})", self.as_str(), describe(&device)),
                device,
            }),
            Ok(other) => Err(self.unusable(&format!("a test sum of 64 ones gave {other}"))),
            Err(why) => Err(self.unusable(&why)),
        }
    }

    fn unusable(self, why: &str) -> DeviceError {
        let fix = match self {
            ComputeDevice::Cuda => "install the NVIDIA driver (libcuda.so.1)",
            _ => "install a Vulkan driver (Debian: apt-get install mesa-vulkan-drivers libvulkan1)",
        };
        DeviceError(format!(
            "learner.device = \"{}\" cannot be used: {}; {fix}, or set learner.device=cpu",
            self.as_str(),
            why.lines().next().unwrap_or("no reason given")
        ))
    }
}

impl std::str::FromStr for ComputeDevice {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<Self, DeviceError> {
        match s {
            "cpu" => Ok(ComputeDevice::Cpu),
            "wgpu" => Ok(ComputeDevice::Wgpu),
            "cuda" => Ok(ComputeDevice::Cuda),
            other => Err(DeviceError(format!(
                "unknown device {other:?}: use cpu, wgpu or cuda"
            ))),
        }
    }
}

/// The error for a device whose feature this build lacks.
#[allow(dead_code)] // unused when every device feature is on
fn not_built(device: ComputeDevice) -> DeviceError {
    let name = device.as_str();
    DeviceError(format!(
        "learner.device = \"{name}\" needs a dtsil-learner built with feature `{name}`: \
         cargo build --release -p learner --features {name}, or set learner.device=cpu"
    ))
}

/// burn's wgpu runtime is initialised once per process; later calls get the same device (or
/// the same error).
#[cfg(feature = "wgpu")]
fn open_wgpu() -> Result<Device, DeviceError> {
    static OPENED: std::sync::OnceLock<Result<Device, DeviceError>> = std::sync::OnceLock::new();
    OPENED
        .get_or_init(|| match quietly(|| Device::wgpu_options().init()) {
            Ok(Ok(device)) => Ok(device),
            Ok(Err(e)) => Err(ComputeDevice::Wgpu.unusable(&format!("no wgpu adapter: {e}"))),
            Err(why) => Err(ComputeDevice::Wgpu.unusable(&why)),
        })
        .clone()
}

#[cfg(not(feature = "wgpu"))]
fn open_wgpu() -> Result<Device, DeviceError> {
    Err(not_built(ComputeDevice::Wgpu))
}

#[cfg(feature = "cuda")]
fn open_cuda() -> Result<Device, DeviceError> {
    Ok(Device::cuda(0))
}

#[cfg(not(feature = "cuda"))]
fn open_cuda() -> Result<Device, DeviceError> {
    Err(not_built(ComputeDevice::Cuda))
}

/// The part's name, where the backend reports one.
#[cfg(any(feature = "wgpu", feature = "cuda"))]
fn describe(device: &Device) -> String {
    let probe = device.clone();
    match quietly(move || probe.identity()) {
        Ok(Some(identity)) => format!("{identity:?}"),
        _ => format!("{device:?}"),
    }
}

#[cfg(not(any(feature = "wgpu", feature = "cuda")))]
fn describe(device: &Device) -> String {
    format!("{device:?}")
}

/// Runs `f`, turning a panic into its message without printing it: burn's runtimes panic
/// where a driver or adapter is missing, and the caller reports that as one line. The panic
/// hook is the process's: one call at a time swaps it, so that two threads opening devices
/// at once cannot leave the silent one in place.
fn quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static SWAPPING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = SWAPPING
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    // Nothing `f` touches is used again after a panic but the message.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    std::panic::set_hook(hook);
    result.map_err(|payload| {
        payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "the runtime panicked".into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_opens_and_its_tensors_are_on_the_host() {
        let cpu = ComputeDevice::Cpu.open().unwrap();
        assert!(on_host(&cpu.device));
        assert!(on_host(&cpu.device.clone().autodiff()));
        assert_eq!("wgpu".parse(), Ok(ComputeDevice::Wgpu));
        let error = "tpu".parse::<ComputeDevice>().unwrap_err().to_string();
        assert!(error.contains("cpu, wgpu or cuda"), "{error}");
    }

    #[cfg(not(feature = "cuda"))]
    #[test]
    fn a_device_this_build_lacks_names_the_feature_to_build() {
        let error = ComputeDevice::Cuda.open().unwrap_err().to_string();
        assert!(
            error.contains("--features cuda") && error.contains("learner.device=cpu"),
            "{error}"
        );
        assert_eq!(error.lines().count(), 1, "{error}");
    }
}
