//! `sheepdog embed`: re-id embeddings of person boxes in an image.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use sheepdog_engine::detect::resolve_model;
use sheepdog_engine::{BackendKind, CropBox, Device, Embedder};

#[derive(clap::Args)]
pub struct Args {
    /// Re-id network (.onnx or an import-onnx safetensors), or `osnet`;
    /// `--reid` as in `track` (`--model` is kept as another name for it).
    #[arg(long = "reid", visible_alias = "model", default_value = "osnet")]
    model: String,
    /// Directory of model files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Print `{"image", "adapter", "embeddings": [[...], ...]}` in box order.
    #[arg(long)]
    json: bool,
    /// The image the boxes are cut from.
    image: PathBuf,
    /// Person boxes in image pixels, each `x1,y1,x2,y2`.
    #[arg(long, required = true, num_args = 1.., value_name = "X1,Y1,X2,Y2")]
    boxes: Vec<String>,
}

fn parse_box(i: usize, s: &str) -> anyhow::Result<[f32; 4]> {
    let v: Vec<f32> = s.split(',').map(|p| p.trim().parse::<f32>()).collect::<Result<_, _>>().with_context(|| format!("box {i} `{s}`: not four numbers"))?;
    let b: [f32; 4] = v.try_into().map_err(|_| anyhow::anyhow!("box {i} `{s}`: expected x1,y1,x2,y2"))?;
    Ok(b)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let boxes: Vec<CropBox> = args.boxes.iter().enumerate().map(|(i, s)| parse_box(i, s).map(|xyxy| CropBox { image: 0, xyxy })).collect::<anyhow::Result<_>>()?;
    let device = Device::new(BackendKind::resolve(args.backend.as_deref())?)?;
    let adapter = device.adapter_name();
    eprintln!("adapter: {adapter} (backend {})", device.backend_name());
    let model = resolve_model(&args.model, args.models.as_deref())?;
    let mut embedder = Embedder::load(device, &model).with_context(|| format!("loading {}", model.display()))?;
    let img = image::open(&args.image).with_context(|| format!("{}: not a readable image", args.image.display()))?.to_rgba8();
    let embeddings = embedder.embed(&[&img], &boxes).with_context(|| format!("{}", args.image.display()))?;
    if args.json {
        println!("{}", json!({ "image": args.image.display().to_string(), "adapter": adapter, "embeddings": embeddings }));
    } else {
        println!("{}: {} embeddings of {} dimensions ({})", args.image.display(), embeddings.len(), embedder.dim, embedder.model_name());
        for (b, e) in boxes.iter().zip(&embeddings) {
            let head: Vec<String> = e.iter().take(6).map(|v| format!("{v:+.4}")).collect();
            println!("  {:?}: [{} ...]", b.xyxy, head.join(" "));
        }
        if embeddings.len() > 1 {
            println!("cosine similarity:");
            for a in &embeddings {
                let row: Vec<String> = embeddings.iter().map(|b| format!("{:.3}", a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>())).collect();
                println!("  {}", row.join(" "));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
