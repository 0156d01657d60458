//! A persistent readback buffer: several device buffers' prefixes copied
//! into one mappable buffer and mapped once. Made once and reused, so a
//! per-frame readback creates no buffers (on software adapters creating and
//! mapping fresh staging buffers every frame is a visible share of a
//! millisecond-scale kernel).

use crate::error::{EngineError, Result};
use crate::gpu::context::GpuContext;

pub struct Readback {
    staging: wgpu::Buffer,
}

impl Readback {
    pub fn new(ctx: &GpuContext, label: &str, bytes: u64) -> Self {
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self { staging }
    }

    pub fn capacity(&self) -> u64 {
        self.staging.size()
    }

    /// Records copies of the first `bytes` of each source (multiples of 4),
    /// packed back to back, submits `encoder`, waits, and hands the mapped
    /// bytes of each region to `read` (in order). Returns what `read` returns.
    pub fn submit_and_read<T>(
        &self,
        ctx: &GpuContext,
        mut encoder: wgpu::CommandEncoder,
        sources: &[(&wgpu::Buffer, u64)],
        read: impl FnOnce(&[&[u8]]) -> T,
    ) -> Result<T> {
        let mut offsets = Vec::with_capacity(sources.len());
        let mut end = 0u64;
        for (src, bytes) in sources {
            if bytes % 4 != 0 || end + bytes > self.staging.size() || *bytes > src.size() {
                return Err(EngineError::Gpu(format!(
                    "readback of {bytes} bytes at {end} from a {}-byte buffer into a {}-byte staging buffer",
                    src.size(),
                    self.staging.size()
                )));
            }
            if *bytes > 0 {
                encoder.copy_buffer_to_buffer(src, 0, &self.staging, end, *bytes);
            }
            offsets.push(end);
            end += bytes;
        }
        ctx.queue.submit([encoder.finish()]);
        let used = end.max(4);
        self.staging.map_async(wgpu::MapMode::Read, ..used, |_| {});
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| EngineError::Gpu(format!("poll: {e}")))?;
        let out = {
            let view = self.staging.get_mapped_range(..used).map_err(|e| EngineError::Gpu(format!("map: {e}")))?;
            let regions: Vec<&[u8]> =
                sources.iter().zip(&offsets).map(|((_, bytes), &o)| &view[o as usize..(o + bytes) as usize]).collect();
            read(&regions)
        };
        self.staging.unmap();
        Ok(out)
    }
}
