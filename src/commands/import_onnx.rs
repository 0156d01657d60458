//! `sheepdog import-onnx`: an ONNX model (with its external data) as one
//! self-contained safetensors file the engine loads like any model.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_engine::onnx::{import, ImportOptions, OnnxModel};

#[derive(clap::Args)]
pub struct Args {
    /// The ONNX model (its external data files beside it).
    model: PathBuf,
    /// The safetensors file to write (parent folders created).
    #[arg(short, long, visible_alias = "output", value_name = "FILE.safetensors")]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let model = OnnxModel::load(&args.model)?;
    // Import once so that an unsupported operator fails here, not at load time.
    let imported = import(&model, ImportOptions::default()).with_context(|| format!("{} cannot run on the engine", args.model.display()))?;
    super::ensure_parent(&args.out)?;
    model.save_safetensors(&args.out)?;
    let params: usize = model.initializers.values().map(|t| t.numel()).sum();
    println!(
        "{} -> {}: opset {}, {} nodes, {} tensors ({params} values), engine graph of {} ops; inputs {:?}, outputs {:?}",
        args.model.display(),
        args.out.display(),
        model.structure.opset,
        model.structure.nodes.len(),
        model.initializers.len(),
        imported.graph.nodes.len(),
        imported.input_dims,
        imported.output_dims
    );
    Ok(ExitCode::SUCCESS)
}
