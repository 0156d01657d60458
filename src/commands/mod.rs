//! One module per subcommand.
pub mod bench;
pub mod bench_cycle;
pub mod bench_ndt;
pub mod bench_route;
pub mod config;
pub mod detect;
pub mod embed;
pub mod import_onnx;
pub mod eval;
pub mod eval_crowdnav;
pub mod eval_localize;
pub mod eval_map2d;
pub mod eval_mot;
pub mod eval_perception;
pub mod lidar;
pub mod map;
pub mod ndt;
pub mod record;
pub mod replay;
pub mod replay_loop;
pub mod ros2;
pub mod run;
pub mod run_outputs;
pub mod sim;
pub mod sim_mapping;
pub mod sim_mission;
pub mod sim_no_robot;
pub mod sim_perception;
pub mod sim_picture;
pub mod track;

use std::path::Path;

/// Creates the parent folders of an output path (so `--out out/x.json`
/// works on a fresh checkout).
pub fn ensure_parent(path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: cannot create the folder: {e}", dir.display()))?;
    }
    Ok(())
}

/// Creates an output file, with its parent folders.
pub fn create_out(path: &Path) -> anyhow::Result<std::fs::File> {
    ensure_parent(path)?;
    std::fs::File::create(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The camera tracker's settings: the defaults, or a TOML file giving any
/// subset of `BoxTrackerConfig`'s fields (unknown fields are an error naming the file).
pub fn tracker_config(path: Option<&Path>) -> anyhow::Result<sheepdog_perception::box_tracker::BoxTrackerConfig> {
    let Some(path) = path else { return Ok(Default::default()) };
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: bad tracker settings: {e}", path.display()))
}

/// A progress bar on stderr for a command that takes more than a second:
/// drawn only on a terminal (indicatif hides it when stderr is piped, so
/// logs and CI output stay clean); `what` names the unit counted.
pub fn progress(len: usize, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len as u64);
    let template = format!("{{spinner}} {{bar:30}} {{pos}}/{{len}} {what} {{elapsed_precise}} eta {{eta}}");
    bar.set_style(indicatif::ProgressStyle::with_template(&template).unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()));
    bar
}

/// Counts by kind for people: `none`, or `crc 3, truncated 1`.
pub fn counts(by_kind: &std::collections::BTreeMap<String, u64>) -> String {
    let parts: Vec<String> = by_kind.iter().filter(|(_, n)| **n > 0).map(|(k, n)| format!("{k} {n}")).collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join(", ")
    }
}
pub mod train;

/// A report as pretty JSON: written to `out` when given (parent folders
/// created), printed when `json`; returns whether it was printed, so that
/// the caller prints its human summary otherwise.
pub fn emit_report<T: serde::Serialize>(report: &T, out: Option<&Path>, json: bool) -> anyhow::Result<bool> {
    let text = serde_json::to_string_pretty(&rounded(serde_json::to_value(report)?))?;
    if let Some(out) = out {
        ensure_parent(out)?;
        std::fs::write(out, format!("{text}\n")).map_err(|e| anyhow::anyhow!("writing {}: {e}", out.display()))?;
    }
    if json {
        println!("{text}");
    }
    Ok(json)
}

/// The detector, the re-id network and the backend: the same flags, help
/// and defaults in every command that runs the camera perception.
#[derive(clap::Args, Debug, Clone)]
pub struct PerceptionModels {
    /// auto | gpu | cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    pub backend: Option<String>,
    #[command(flatten)]
    pub files: ModelFiles,
}

/// The detector's and the re-id network's files (commands with their own
/// `--backend` flatten this alone).
#[derive(clap::Args, Debug, Clone)]
pub struct ModelFiles {
    /// Detector: a model file or a name looked up in --models, $SHEEPDOG_MODELS, the shared folder's models/.
    #[arg(long, default_value = "yolov8n")]
    pub model: String,
    /// Re-id network: a model file or a name, looked up as --model is.
    #[arg(long, default_value = "osnet")]
    pub reid: String,
    /// Directory of model files.
    #[arg(long)]
    pub models: Option<std::path::PathBuf>,
}

impl ModelFiles {
    pub fn detector_path(&self) -> anyhow::Result<std::path::PathBuf> {
        Ok(sheepdog_engine::detect::resolve_model(&self.model, self.models.as_deref())?)
    }

    pub fn reid_path(&self) -> anyhow::Result<std::path::PathBuf> {
        Ok(sheepdog_engine::detect::resolve_model(&self.reid, self.models.as_deref())?)
    }

    /// Both networks when `wanted` (cameras that give pictures), else neither.
    pub fn load_if(&self, wanted: bool, device: &sheepdog_engine::Device) -> anyhow::Result<(Option<sheepdog_engine::Detector>, Option<sheepdog_engine::Embedder>)> {
        if !wanted {
            return Ok((None, None));
        }
        let (detector, embedder) = self.load(device)?;
        Ok((Some(detector), Some(embedder)))
    }

    /// Both networks on `device` (default detection settings), named on stderr.
    pub fn load(&self, device: &sheepdog_engine::Device) -> anyhow::Result<(sheepdog_engine::Detector, sheepdog_engine::Embedder)> {
        let (det, reid) = (self.detector_path()?, self.reid_path()?);
        eprintln!("perception: detector {}, re-id {}", det.display(), reid.display());
        let detector = sheepdog_engine::Detector::load(device.clone(), &det, sheepdog_engine::DetectConfig::default()).map_err(|e| anyhow::anyhow!("loading {}: {e}", det.display()))?;
        let embedder = sheepdog_engine::Embedder::load(device.clone(), &reid).map_err(|e| anyhow::anyhow!("loading {}: {e}", reid.display()))?;
        Ok((detector, embedder))
    }
}

/// Significant digits kept in a JSON report: no measurement here is known
/// to better than one part in a million, and f64 noise such as
/// `1.1100000000097054` only hides the figure.
pub const JSON_SIGNIFICANT_DIGITS: i32 = 6;

/// The value with every float rounded to [`JSON_SIGNIFICANT_DIGITS`]
/// significant digits (integers and everything else unchanged).
pub fn rounded(value: serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match value {
        Value::Number(n) if n.is_f64() => {
            let x = n.as_f64().unwrap_or(0.0);
            if x == 0.0 || !x.is_finite() {
                return Value::Number(n);
            }
            // Dividing by an exact power of ten (never by 0.01, which is not
            // exact) keeps the rounded figure's shortest decimal form.
            let e = JSON_SIGNIFICANT_DIGITS - 1 - x.abs().log10().floor() as i32;
            let r = if e >= 0 {
                let p = 10f64.powi(e);
                (x * p).round() / p
            } else {
                let p = 10f64.powi(-e);
                (x / p).round() * p
            };
            serde_json::Number::from_f64(r).map_or(Value::Number(n), Value::Number)
        }
        Value::Array(items) => Value::Array(items.into_iter().map(rounded).collect()),
        Value::Object(map) => Value::Object(map.into_iter().map(|(k, v)| (k, rounded(v))).collect()),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::rounded;
    use serde_json::json;

    #[test]
    fn reports_keep_six_significant_digits() {
        let v = rounded(json!({"a": 1.1100000000097054, "b": [0.07503884251202367, 289.52353, 12345678.9], "n": 7, "z": 0.0, "s": "x"}));
        assert_eq!(v, json!({"a": 1.11, "b": [0.0750388, 289.524, 12345700.0], "n": 7, "z": 0.0, "s": "x"}));
    }
}
