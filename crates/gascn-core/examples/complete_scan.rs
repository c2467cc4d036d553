//! Complete a partial scan with the bundled model, as a robotics stack would embed gascn.
//!
//! ```sh
//! cargo run --release -p gascn-core --example complete_scan -- examples/data/006_mustard_bottle_partial.pcd out.ply
//! ```
//!
//! The input can be PLY, PCD, NPY or XYZ in any units; the output is in the same units and
//! frame, with a unit normal per point.

use gascn_core::complete::{Completer, CompleterOptions};
use gascn_core::io::{read_point_cloud, write_point_cloud};
use gascn_core::PointCloud;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(input), Some(output)) = (args.next(), args.next()) else {
        eprintln!("usage: complete_scan INPUT OUTPUT");
        std::process::exit(2);
    };
    // One Completer per process: it is Send + Sync, so share it (e.g. in an Arc) between the
    // threads of a perception pipeline rather than loading the model per call.
    let completer = Completer::default_model(CompleterOptions {
        // Minus gravity in the scan's frame, when the camera is not z-up (e.g. an optical
        // frame is y-down: `Some([0.0, -1.0, 0.0])`).
        up: None,
        ..CompleterOptions::default()
    })?;
    let scan = read_point_cloud(&input)?;
    let start = std::time::Instant::now();
    let done = completer.complete(&scan.points)?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let cloud = PointCloud::new(done.fine, done.normals, None)?;
    write_point_cloud(&output, &cloud)?;
    println!(
        "{input}: {} points -> {output}: {} points with normals in {ms:.1} ms on {:?}",
        done.input_points,
        cloud.len(),
        completer.device()
    );
    Ok(())
}
