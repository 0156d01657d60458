//! One module per subcommand.
pub mod bench;
pub mod bench_cycle;
pub mod config;
pub mod detect;
pub mod embed;
pub mod import_onnx;
pub mod eval;
pub mod eval_localize;
pub mod eval_perception;
pub mod lidar;
pub mod record;
pub mod replay;
pub mod run;
pub mod sim;
pub mod sim_mapping;
pub mod sim_perception;
pub mod track;
