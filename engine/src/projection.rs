//! LiDAR-to-camera projection of a whole sweep into every camera at once:
//! per camera a depth image (nearest point per pixel) and, for every
//! detection box, the depths of the points inside it (what the per-person
//! RANSAC depth works on). WGSL (`shaders/lidar_project.wgsl`) with this
//! file's CPU reference.

use std::sync::Arc;

use crate::device::Device;
use crate::error::{EngineError, Result};
use crate::gpu::context::{flat_workgroups, GpuContext};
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

/// Projection on the GPU: buffers sized once for `max_points` and
/// `max_boxes`; each call is one submission (clear + project) and one readback.
pub struct GpuProjector {
    ctx: Arc<GpuContext>,
    cameras: Vec<ProjectionCamera>,
    max_points: usize,
    max_boxes: usize,
    cap: usize,
    points: wgpu::Buffer,
    camera_buf: wgpu::Buffer,
    boxes: wgpu::Buffer,
    depth: wgpu::Buffer,
    counts: wgpu::Buffer,
    box_depth: wgpu::Buffer,
    params: wgpu::Buffer,
    clear: Arc<wgpu::ComputePipeline>,
    project: Arc<wgpu::ComputePipeline>,
    pixels: usize,
}

impl GpuProjector {
    pub fn new(ctx: Arc<GpuContext>, cameras: &[ProjectionCamera], max_points: usize, max_boxes: usize, cap: usize) -> Result<Self> {
        if cameras.is_empty() {
            return Err(EngineError::Input("projection needs at least one camera".into()));
        }
        let pixels: usize = cameras.iter().map(|c| (c.width * c.height) as usize).sum();
        let points = ctx.storage_buffer("lidar.points", (max_points.max(1) * 16) as u64);
        let camera_buf = ctx.storage_buffer("lidar.cameras", (cameras.len() * 112) as u64);
        let boxes = ctx.storage_buffer("lidar.boxes", (max_boxes.max(1) * 16) as u64);
        let depth = ctx.storage_buffer("lidar.depth", (pixels * 4) as u64);
        let counts = ctx.storage_buffer("lidar.box_count", (max_boxes.max(1) * 4) as u64);
        let box_depth = ctx.storage_buffer("lidar.box_depth", (max_boxes.max(1) * cap.max(1) * 4) as u64);
        let params = ctx.uniform_buffer("lidar.params", &[0, 0, 0, 0]);
        let clear = ctx.pipeline(shaders::LIDAR_CLEAR)?;
        let project = ctx.pipeline(shaders::LIDAR_PROJECT)?;
        Ok(Self { ctx, cameras: cameras.to_vec(), max_points, max_boxes, cap, points, camera_buf, boxes, depth, counts, box_depth, params, clear, project, pixels })
    }

    pub fn project(&mut self, points: &[[f32; 3]], boxes: &[ProjectionBox]) -> Result<Projection> {
        self.project_with(points, boxes, true)
    }

    /// With `read_depth` false only the box depths come back (the cycle's
    /// path: the depth images stay on the device, saving a 1.2 Mpixel
    /// readback per sweep).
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
        // Non-finite points are dropped here, as the CPU reference skips them.
        let pts: Vec<[f32; 4]> = points.iter().filter(|p| p.iter().all(|v| v.is_finite())).map(|p| [p[0], p[1], p[2], 1.0]).collect();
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
        let q = &self.ctx.queue;
        q.write_buffer(&self.camera_buf, 0, bytemuck::cast_slice(&cam_words));
        if !pts.is_empty() {
            q.write_buffer(&self.points, 0, bytemuck::cast_slice(&pts));
        }
        if !box_words.is_empty() {
            q.write_buffer(&self.boxes, 0, bytemuck::cast_slice(&box_words));
        }
        q.write_buffer(&self.params, 0, bytemuck::cast_slice(&[pts.len() as u32, self.cameras.len() as u32, boxes.len() as u32, self.cap as u32]));
        let buffers = [&self.points, &self.camera_buf, &self.boxes, &self.depth, &self.counts, &self.box_depth, &self.params];
        let clear_bg = self.ctx.bind_group_partial(&self.clear, "lidar.clear", &buffers, &[3, 4]);
        let project_bg = self.ctx.bind_group(&self.project, "lidar.project", &buffers);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            let (x, y) = flat_workgroups(self.pixels.max(self.max_boxes));
            pass.set_pipeline(&self.clear);
            pass.set_bind_group(0, &clear_bg, &[]);
            pass.dispatch_workgroups(x, y, 1);
            if !pts.is_empty() {
                let (x, y) = flat_workgroups(pts.len());
                pass.set_pipeline(&self.project);
                pass.set_bind_group(0, &project_bg, &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        let mut reads = vec![(&self.counts, (boxes.len().max(1) * 4) as u64), (&self.box_depth, (boxes.len().max(1) * self.cap.max(1) * 4) as u64)];
        if read_depth {
            reads.push((&self.depth, (self.pixels * 4) as u64));
        }
        let out = self.ctx.submit_and_read(encoder, &reads)?;
        let counts: Vec<u32> = bytemuck::pod_collect_to_vec(&out[0]);
        let depths: Vec<f32> = bytemuck::pod_collect_to_vec(&out[1]);
        let mut depth = Vec::with_capacity(self.cameras.len());
        if read_depth {
            let raw_depth: Vec<u32> = bytemuck::pod_collect_to_vec(&out[2]);
            let mut start = 0;
            for cam in &self.cameras {
                let n = (cam.width * cam.height) as usize;
                depth.push(raw_depth[start..start + n].iter().map(|&b| if b == u32::MAX { f32::INFINITY } else { f32::from_bits(b) }).collect());
                start += n;
            }
        }
        let mut box_depths = vec![Vec::new(); boxes.len()];
        let mut box_hits = vec![0usize; boxes.len()];
        for (slot, &i) in order.iter().enumerate() {
            let hits = counts[slot] as usize;
            box_hits[i] = hits;
            box_depths[i] = depths[slot * self.cap..slot * self.cap + hits.min(self.cap)].to_vec();
        }
        Ok(Projection { depth, box_depths, box_hits })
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
