//! Networks, one file per model, each assembled top-down from small blocks
//! with `load(vb, ...)` and `forward(graph, x)` (candle's layout; `forward`
//! records ops into the engine's graph).

pub mod crowdmove;
pub mod fastestv2;
pub mod yolov8;
