//! Completes a partial cloud file with a model, writing the completion beside it:
//!
//! ```text
//! cargo run --release -p transsc-completion --example complete_file -- partial.ply full.ply [model]
//! ```
//!
//! Any format `cloud::io` reads (PLY, PCD, NPY, XYZ, ...), metres in and out; the model
//! defaults to the shipped `models/transsc-cpu.safetensors`.

use std::path::PathBuf;

use completion::Completer;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let (input, output) = match args.as_slice() {
        [input, output, ..] => (input, output),
        _ => return Err("usage: complete_file INPUT OUTPUT [MODEL]".into()),
    };
    let model = args.get(2).cloned().unwrap_or_else(|| {
        PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/transsc-cpu.safetensors"
        ))
    });
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let completer = Completer::load(&model)?.with_threads(threads)?;
    let partial = cloud::io::read_point_cloud(input)?;
    let completed = completer.complete(&partial, 0)?;
    cloud::io::write_point_cloud(output, &completed)?;
    println!(
        "{} points -> {} points in {}",
        partial.len(),
        completed.len(),
        output.display()
    );
    Ok(())
}
