//! Training-step benchmark: forward and backward time of the anchor network for one batch of 16
//! on this CPU, for the default and a wider configuration. Run:
//!
//! ```text
//! cargo run -p agile-learn --example train_step_bench
//! ```

use agile_learn::model::net::{init_params, AnchorNet, NetConfig};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dev = Device::Cpu;
    for cfg in [
        NetConfig::default(),
        NetConfig {
            widths: [16, 32, 64],
            head: 16,
            face: None,
        },
    ] {
        let vm = VarMap::new();
        init_params(&cfg, &vm, 1, &dev)?;
        let net = AnchorNet::new(cfg, VarBuilder::from_varmap(&vm, DType::F32, &dev))?;
        let x = Tensor::randn(0f32, 1.0, (16, 4, 120, 160), &dev)?;
        let t = std::time::Instant::now();
        let y = net.forward(&x)?;
        let f = t.elapsed();
        let t = std::time::Instant::now();
        let _grads = y.sqr()?.sum_all()?.backward()?;
        let b = t.elapsed();
        println!("{cfg:?}: batch 16 forward {f:.2?}, backward {b:.2?}");
    }
    Ok(())
}
