//! Device selection for everything that runs on libtorch.

/// The device gascn runs tensors on when the caller does not choose: CUDA when libtorch was
/// built with CUDA and a GPU is visible, else the CPU.
#[must_use]
pub fn default_device() -> tch::Device {
    tch::Device::cuda_if_available()
}

/// Parses a user's device string: `"auto"`, `"cpu"`, `"cuda"` or `"cuda:N"`.
pub fn parse_device(s: &str) -> crate::Result<tch::Device> {
    match s {
        "auto" => Ok(default_device()),
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" => Ok(tch::Device::Cuda(0)),
        _ => s
            .strip_prefix("cuda:")
            .and_then(|n| n.parse::<usize>().ok())
            .map(tch::Device::Cuda)
            .ok_or_else(|| {
                crate::Error::invalid(
                    "device",
                    format!("{s:?}: expected auto, cpu, cuda or cuda:N"),
                )
            }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_devices() {
        assert_eq!(parse_device("cpu").unwrap(), tch::Device::Cpu);
        assert_eq!(parse_device("cuda:1").unwrap(), tch::Device::Cuda(1));
        assert!(parse_device("tpu").is_err());
        // On this CPU-only machine "auto" must fall back to the CPU; on a GPU box it is CUDA.
        let auto = parse_device("auto").unwrap();
        assert_eq!(auto == tch::Device::Cpu, !tch::Cuda::is_available());
    }
}
