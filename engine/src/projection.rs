//! LiDAR-to-camera projection of a whole sweep into every camera at once:
//! per camera a depth image (nearest point per pixel) and, for every
//! detection box, the depths of the points inside it (what the per-person
//! RANSAC depth works on). WGSL (`shaders/lidar_project.wgsl`) with this
//! file's CPU reference.

use std::sync::Arc;

use crate::device::Device;
use crate::error::{EngineError, Result};
use crate::gpu::context::GpuContext;
use crate::gpu::readback::Readback;
use crate::gpu::uniforms::{LidarParams, Uniform};
use crate::shaders;

/// A camera as the projection sees it: pinhole intrinsics with
/// radial-tangential distortion and the rigid `camera_from_lidar` transform
/// (rows of [R | t]; optical frame x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectionCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Radial k1, k2, k3 and tangential p1, p2 (OpenCV's model).
    pub k1: f32,
    pub k2: f32,
    pub k3: f32,
    pub p1: f32,
    pub p2: f32,
    pub camera_from_lidar: [[f32; 4]; 3],
    /// Points nearer than this (metres, along the optical axis) are ignored.
    pub near: f32,
}

impl ProjectionCamera {
    /// Pixel coordinates and depth of a LiDAR-frame point, if it lands in the image.
    pub fn project(&self, p: [f32; 3]) -> Option<(f32, f32, f32)> {
        let row = |r: &[f32; 4]| r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + r[3];
        let z = row(&self.camera_from_lidar[2]);
        // Negated so that a NaN depth is rejected too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(z > self.near) {
            return None;
        }
        let xn = row(&self.camera_from_lidar[0]) / z;
        let yn = row(&self.camera_from_lidar[1]) / z;
        let rr = xn * xn + yn * yn;
        let radial = 1.0 + rr * (self.k1 + rr * (self.k2 + rr * self.k3));
        let xd = xn * radial + 2.0 * self.p1 * xn * yn + self.p2 * (rr + 2.0 * xn * xn);
        let yd = yn * radial + self.p1 * (rr + 2.0 * yn * yn) + 2.0 * self.p2 * xn * yn;
        let (u, v) = (self.fx * xd + self.cx, self.fy * yd + self.cy);
        (u >= 0.0 && v >= 0.0 && u < self.width as f32 && v < self.height as f32).then_some((u, v, z))
    }
}

/// A detection box in camera `camera`'s pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectionBox {
    pub camera: usize,
    pub xyxy: [f32; 4],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    /// Per camera, row-major depth in metres; +inf where no point landed
    /// (empty when the caller asked for box depths only).
    pub depth: Vec<Vec<f32>>,
    /// Per box (in the caller's order), the depths of the points inside it
    /// (order unspecified; at most `cap`).
    pub box_depths: Vec<Vec<f32>>,
    /// Per box, how many points fell inside (may exceed `cap`).
    pub box_hits: Vec<usize>,
}

fn check_boxes(cameras: &[ProjectionCamera], boxes: &[ProjectionBox]) -> Result<()> {
    for (i, b) in boxes.iter().enumerate() {
        if b.camera >= cameras.len() || b.xyxy.iter().any(|v| !v.is_finite()) {
            return Err(EngineError::Input(format!("box {i} ({b:?}) has no camera or a non-finite coordinate")));
        }
    }
    Ok(())
}

/// The CPU reference.
pub fn project_cpu(points: &[[f32; 3]], cameras: &[ProjectionCamera], boxes: &[ProjectionBox], cap: usize) -> Result<Projection> {
    check_boxes(cameras, boxes)?;
    let mut depth: Vec<Vec<f32>> = cameras.iter().map(|c| vec![f32::INFINITY; (c.width * c.height) as usize]).collect();
    let mut box_depths = vec![Vec::new(); boxes.len()];
    let mut box_hits = vec![0usize; boxes.len()];
    for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        for (c, cam) in cameras.iter().enumerate() {
            let Some((u, v, z)) = cam.project(*p) else { continue };
            let pix = v as usize * cam.width as usize + u as usize;
            depth[c][pix] = depth[c][pix].min(z);
            for (b, bx) in boxes.iter().enumerate().filter(|(_, b)| b.camera == c) {
                let [x1, y1, x2, y2] = bx.xyxy;
                if u >= x1 && v >= y1 && u < x2 && v < y2 {
                    box_hits[b] += 1;
                    if box_depths[b].len() < cap {
                        box_depths[b].push(z);
                    }
                }
            }
        }
    }
    Ok(Projection { depth, box_depths, box_hits })
}

/// Projection on the GPU. Everything is made once for `max_points` and
/// `max_boxes` (buffers, bind groups, the readback buffer); a call writes
/// the points, zeroes a few counters, runs one dispatch (two with depth
/// images) and reads back only what it filled, in one submission.
pub struct GpuProjector {
    ctx: Arc<GpuContext>,
    cameras: Vec<ProjectionCamera>,
    max_points: usize,
    max_boxes: usize,
    cap: usize,
    points: wgpu::Buffer,
    camera_buf: wgpu::Buffer,
    boxes: wgpu::Buffer,
    counters: wgpu::Buffer,
    box_depth: wgpu::Buffer,
    touched: wgpu::Buffer,
    params: wgpu::Buffer,
    project: Arc<wgpu::ComputePipeline>,
    gather: Arc<wgpu::ComputePipeline>,
    project_bg: wgpu::BindGroup,
    gather_bg: wgpu::BindGroup,
    readback: Readback,
    staging_points: Vec<[f32; 4]>,
    /// The depth images, kept empty between calls (see the shader's header).
    _depth: wgpu::Buffer,
}

/// Threads of the project and gather kernels' grid-stride loops (a few
/// workgroups keep every core busy; more only add per-workgroup cost on
/// software adapters and were no faster there).
const PROJECT_THREADS: u32 = 64 * 32;
const GATHER_THREADS: u32 = 64 * 32;
/// Cameras and boxes are uniform arrays of these fixed sizes (see the
/// shader): measured faster than storage buffers on lavapipe.
const MAX_CAMERAS: usize = 8;
const MAX_BOXES: usize = 1024;

impl GpuProjector {
    pub fn new(ctx: Arc<GpuContext>, cameras: &[ProjectionCamera], max_points: usize, max_boxes: usize, cap: usize) -> Result<Self> {
        if cameras.is_empty() || cameras.len() > MAX_CAMERAS {
            return Err(EngineError::Input(format!("projection takes 1 to {MAX_CAMERAS} cameras, not {}", cameras.len())));
        }
        if max_boxes > MAX_BOXES {
            return Err(EngineError::Input(format!("projection takes at most {MAX_BOXES} boxes per sweep, not {max_boxes}")));
        }
        // The depth image compares depths by their bits, which order like
        // the values only for positive floats.
        if let Some((i, c)) = cameras.iter().enumerate().find(|(_, c)| !(c.near >= 0.0 && c.near.is_finite())) {
            return Err(EngineError::Input(format!("camera {i}: near plane {} must be finite and >= 0", c.near)));
        }
        let pixels: usize = cameras.iter().map(|c| (c.width * c.height) as usize).sum();
        let (max_points, max_boxes, cap) = (max_points.max(1), max_boxes.max(1), cap.max(1));
        // Each point lands on at most one pixel per camera.
        let touched_cap = max_points * cameras.len();
        let points = ctx.storage_buffer("lidar.points", (max_points * 16) as u64);
        let camera_buf = ctx.uniform_buffer("lidar.cameras", &[0u32; MAX_CAMERAS * 28]);
        let boxes = ctx.uniform_buffer("lidar.boxes", &[0u32; MAX_BOXES * 4]);
        let depth = ctx.storage_buffer("lidar.depth", (pixels * 4) as u64);
        let counters = ctx.storage_buffer("lidar.counters", ((1 + max_boxes) * 4) as u64);
        let box_depth = ctx.storage_buffer("lidar.box_depth", (max_boxes * cap * 4) as u64);
        let touched = ctx.storage_buffer("lidar.touched", (touched_cap * 8) as u64);
        let params = ctx.uniform_buffer("lidar.params", LidarParams::default().words());
        let project = ctx.pipeline_specialized(shaders::LIDAR_PROJECT, &[("CAMERAS", cameras.len() as u32)])?;
        let gather = ctx.pipeline(shaders::LIDAR_GATHER)?;
        let buffers = [&points, &camera_buf, &boxes, &depth, &counters, &box_depth, &touched, &params];
        let project_bg = ctx.bind_group(&project, "lidar.project", &buffers);
        let gather_bg = ctx.bind_group_partial(&gather, "lidar.gather", &buffers, &[3, 4, 6, 7]);
        let readback = Readback::new(&ctx, "lidar.readback", (((1 + max_boxes) + max_boxes * cap) * 4 + touched_cap * 8) as u64);
        // wgpu zero-fills new buffers; cleared here as well so the "empty
        // image" invariant does not rest on that alone.
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&depth, 0, None);
        ctx.queue.submit([encoder.finish()]);
        Ok(Self {
            ctx, cameras: cameras.to_vec(), max_points, max_boxes, cap, points, camera_buf, boxes, counters, box_depth, touched,
            params, project, gather, project_bg, gather_bg, readback, staging_points: Vec::new(), _depth: depth,
        })
    }

    pub fn project(&mut self, points: &[[f32; 3]], boxes: &[ProjectionBox]) -> Result<Projection> {
        self.project_with(points, boxes, true)
    }

    /// With `read_depth` false only the box depths are computed and come
    /// back (the cycle's path: no depth images at all).
    pub fn project_with(&mut self, points: &[[f32; 3]], boxes: &[ProjectionBox], read_depth: bool) -> Result<Projection> {
        check_boxes(&self.cameras, boxes)?;
        if points.len() > self.max_points || boxes.len() > self.max_boxes {
            return Err(EngineError::Input(format!(
                "{} points / {} boxes exceed the projector's {} / {}",
                points.len(),
                boxes.len(),
                self.max_points,
                self.max_boxes
            )));
        }
        let q = &self.ctx.queue;
        // Non-finite points are dropped here, as the CPU reference skips
        // them (into a buffer kept across calls).
        self.staging_points.clear();
        self.staging_points.extend(points.iter().filter(|p| p.iter().all(|v| v.is_finite())).map(|p| [p[0], p[1], p[2], 1.0]));
        let n_points = self.staging_points.len();
        if n_points > 0 {
            q.write_buffer(&self.points, 0, bytemuck::cast_slice(&self.staging_points));
        }
        // The kernel walks each camera's boxes as one run: sort by camera.
        let mut order: Vec<usize> = (0..boxes.len()).collect();
        order.sort_by_key(|&i| boxes[i].camera);
        let mut cam_words: Vec<u32> = Vec::with_capacity(self.cameras.len() * 28);
        let mut offset = 0u32;
        for (c, cam) in self.cameras.iter().enumerate() {
            let first = order.iter().position(|&i| boxes[i].camera == c).unwrap_or(0) as u32;
            let count = order.iter().filter(|&&i| boxes[i].camera == c).count() as u32;
            let f = |v: f32| v.to_bits();
            for r in &cam.camera_from_lidar {
                cam_words.extend(r.map(f));
            }
            cam_words.extend([f(cam.fx), f(cam.fy), f(cam.cx), f(cam.cy)]);
            cam_words.extend([f(cam.k1), f(cam.k2), f(cam.p1), f(cam.p2)]);
            cam_words.extend([f(cam.k3), f(cam.near), f(cam.width as f32), f(cam.height as f32)]);
            cam_words.extend([offset, first, count, 0]);
            offset += cam.width * cam.height;
        }
        let box_words: Vec<f32> = order.iter().flat_map(|&i| boxes[i].xyxy).collect();
        q.write_buffer(&self.camera_buf, 0, bytemuck::cast_slice(&cam_words));
        if !box_words.is_empty() {
            q.write_buffer(&self.boxes, 0, bytemuck::cast_slice(&box_words));
        }
        let touched_cap = (self.max_points * self.cameras.len()) as u32;
        let params = LidarParams {
            points: n_points as u32, cameras: self.cameras.len() as u32, boxes: boxes.len() as u32, cap: self.cap as u32,
            with_depth: u32::from(read_depth), touched_cap, gather_threads: GATHER_THREADS, project_threads: PROJECT_THREADS,
        };
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let counter_bytes = ((1 + boxes.len()) * 4) as u64;
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&self.counters, 0, Some(counter_bytes));
        if n_points > 0 {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.project);
            pass.set_bind_group(0, &self.project_bg, &[]);
            pass.dispatch_workgroups(PROJECT_THREADS / 64, 1, 1);
            if read_depth {
                pass.set_pipeline(&self.gather);
                pass.set_bind_group(0, &self.gather_bg, &[]);
                pass.dispatch_workgroups(GATHER_THREADS / 64, 1, 1);
            }
        }
        // Only what this call can have filled: its boxes' slots and, with
        // images, as many touched pixels as its points can reach.
        let mut reads = vec![(&self.counters, counter_bytes), (&self.box_depth, (boxes.len() * self.cap * 4) as u64)];
        if read_depth {
            reads.push((&self.touched, (n_points * self.cameras.len() * 8) as u64));
        }
        let cap = self.cap;
        let cameras = &self.cameras;
        self.readback.submit_and_read(&self.ctx, encoder, &reads, |regions| {
            let counts: &[u32] = bytemuck::cast_slice(regions[0]);
            let depths: &[f32] = bytemuck::cast_slice(regions[1]);
            let mut box_depths = vec![Vec::new(); boxes.len()];
            let mut box_hits = vec![0usize; boxes.len()];
            for (slot, &i) in order.iter().enumerate() {
                let hits = counts[1 + slot] as usize;
                box_hits[i] = hits;
                box_depths[i] = depths[slot * cap..slot * cap + hits.min(cap)].to_vec();
            }
            let mut depth = Vec::new();
            if read_depth {
                let pairs: &[[u32; 2]] = bytemuck::cast_slice(regions[2]);
                let touched = (counts[0] as usize).min(pairs.len());
                depth = cameras.iter().map(|c| vec![f32::INFINITY; (c.width * c.height) as usize]).collect();
                for &[pix, bits] in &pairs[..touched] {
                    // Camera images lie back to back in the device buffer.
                    let mut rest = pix as usize;
                    for img in depth.iter_mut() {
                        if rest < img.len() {
                            img[rest] = f32::from_bits(bits);
                            break;
                        }
                        rest -= img.len();
                    }
                }
            }
            Projection { depth, box_depths, box_hits }
        })
    }
}

/// Projection on whatever backend a [`Device`] is.
pub enum Projector {
    Gpu(Box<GpuProjector>),
    Cpu { cameras: Vec<ProjectionCamera>, cap: usize },
}

impl Projector {
    pub fn new(device: &Device, cameras: &[ProjectionCamera], max_points: usize, max_boxes: usize, cap: usize) -> Result<Self> {
        Ok(match device {
            Device::Gpu(ctx) => Projector::Gpu(Box::new(GpuProjector::new(ctx.clone(), cameras, max_points, max_boxes, cap)?)),
            Device::Cpu => Projector::Cpu { cameras: cameras.to_vec(), cap },
        })
    }

    pub fn project(&mut self, points: &[[f32; 3]], boxes: &[ProjectionBox]) -> Result<Projection> {
        self.project_with(points, boxes, true)
    }

    /// See [`GpuProjector::project_with`]; the CPU reference always has the images.
    pub fn project_with(&mut self, points: &[[f32; 3]], boxes: &[ProjectionBox], read_depth: bool) -> Result<Projection> {
        match self {
            Projector::Gpu(g) => g.project_with(points, boxes, read_depth),
            Projector::Cpu { cameras, cap } => project_cpu(points, cameras, boxes, *cap),
        }
    }
}
