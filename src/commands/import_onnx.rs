//! `sheepdog import-onnx`: an ONNX model (with its external data) as one
//! self-contained safetensors file the engine loads like any model.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_engine::onnx::{import, ImportOptions, OnnxModel};

#[derive(clap::Args)]
pub struct Args {
    model: PathBuf,
    /// Output safetensors file.
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let model = OnnxModel::load(&args.model)?;
    // Import once so that an unsupported operator fails here, not at load time.
    let imported = import(&model, ImportOptions::default()).with_context(|| format!("{} cannot run on the engine", args.model.display()))?;
    model.save_safetensors(&args.output)?;
    let params: usize = model.initializers.values().map(|t| t.numel()).sum();
    println!(
        "{} -> {}: opset {}, {} nodes, {} tensors ({params} values), engine graph of {} ops; inputs {:?}, outputs {:?}",
        args.model.display(),
        args.output.display(),
        model.structure.opset,
        model.structure.nodes.len(),
        model.initializers.len(),
        imported.graph.nodes.len(),
        imported.input_dims,
        imported.output_dims
    );
    Ok(ExitCode::SUCCESS)
}
