use super::*;
use tch::{nn::VarStore, Device, Kind, Tensor};

fn count(cfg: &ModelConfig) -> i64 {
    let vs = VarStore::new(Device::Cpu);
    Gascn::new(&vs.root(), cfg).unwrap();
    parameter_count(&vs)
}

#[test]
fn parameter_counts() {
    for name in config::PRESETS {
        println!("{name}: {}", count(&ModelConfig::preset(name).unwrap()));
    }
}
