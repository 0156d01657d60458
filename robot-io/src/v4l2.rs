//! Live cameras through Video4Linux2 (feature `v4l2`): memory-mapped
//! streaming capture of YUYV or MJPEG frames, converted to RGB.
//!
//! The kernel structs are written at their documented x86_64/aarch64
//! offsets into byte buffers rather than mirrored as `repr(C)` types, and
//! the ioctl request numbers are computed the way `<linux/ioctl.h>` does;
//! the pure parts (request numbers, pixel conversion) are tested without a
//! device. The capture path itself needs a camera to exercise.

/// `_IOC(dir, type, nr, size)` from `<asm-generic/ioctl.h>`.
pub const fn ioc(dir: u32, ty: u8, nr: u8, size: usize) -> u32 {
    (dir << 30) | ((size as u32) << 16) | ((ty as u32) << 8) | nr as u32
}
const IOC_WRITE: u32 = 1;
const IOC_READ: u32 = 2;

/// Sizes of the kernel structs on 64-bit Linux.
pub const SIZEOF_CAPABILITY: usize = 104;
pub const SIZEOF_FORMAT: usize = 208;
pub const SIZEOF_REQUESTBUFFERS: usize = 20;
pub const SIZEOF_BUFFER: usize = 88;

pub const VIDIOC_QUERYCAP: u32 = ioc(IOC_READ, b'V', 0, SIZEOF_CAPABILITY);
pub const VIDIOC_S_FMT: u32 = ioc(IOC_READ | IOC_WRITE, b'V', 5, SIZEOF_FORMAT);
pub const VIDIOC_REQBUFS: u32 = ioc(IOC_READ | IOC_WRITE, b'V', 8, SIZEOF_REQUESTBUFFERS);
pub const VIDIOC_QUERYBUF: u32 = ioc(IOC_READ | IOC_WRITE, b'V', 9, SIZEOF_BUFFER);
pub const VIDIOC_QBUF: u32 = ioc(IOC_READ | IOC_WRITE, b'V', 15, SIZEOF_BUFFER);
pub const VIDIOC_DQBUF: u32 = ioc(IOC_READ | IOC_WRITE, b'V', 17, SIZEOF_BUFFER);
pub const VIDIOC_STREAMON: u32 = ioc(IOC_WRITE, b'V', 18, 4);
pub const VIDIOC_STREAMOFF: u32 = ioc(IOC_WRITE, b'V', 19, 4);

pub const fn fourcc(a: u8, b: u8, c: u8, d: u8) -> u32 {
    a as u32 | (b as u32) << 8 | (c as u32) << 16 | (d as u32) << 24
}
pub const PIX_YUYV: u32 = fourcc(b'Y', b'U', b'Y', b'V');
pub const PIX_MJPEG: u32 = fourcc(b'M', b'J', b'P', b'G');

/// YUYV 4:2:2 (BT.601, limited range) to packed RGB8. `stride` is the
/// source's bytes per line. Short input yields black for missing pixels.
pub fn yuyv_to_rgb(src: &[u8], width: usize, height: usize, stride: usize) -> Vec<u8> {
    let mut out = vec![0u8; width * height * 3];
    let conv = |y: u8, u: u8, v: u8| {
        let c = y as f32 - 16.0;
        let d = u as f32 - 128.0;
        let e = v as f32 - 128.0;
        let cl = |x: f32| x.round().clamp(0.0, 255.0) as u8;
        [cl(1.164 * c + 1.596 * e), cl(1.164 * c - 0.392 * d - 0.813 * e), cl(1.164 * c + 2.017 * d)]
    };
    for row in 0..height {
        let line = match src.get(row * stride..row * stride + width * 2) {
            Some(l) => l,
            None => break,
        };
        for (px, q) in line.chunks_exact(4).enumerate() {
            let (y0, u, y1, v) = (q[0], q[1], q[2], q[3]);
            let o = (row * width + px * 2) * 3;
            out[o..o + 3].copy_from_slice(&conv(y0, u, v));
            if px * 2 + 1 < width {
                out[o + 3..o + 6].copy_from_slice(&conv(y1, u, v));
            }
        }
    }
    out
}

#[cfg(feature = "v4l2")]
pub use device::V4l2Camera;

#[cfg(feature = "v4l2")]
mod device {
    use super::*;
    use crate::error::{Result, RobotIoError};
    use crate::types::{CameraFrame, CameraInfo, PixelFormat};
    use std::path::{Path, PathBuf};

    const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
    const MEMORY_MMAP: u32 = 1;
    const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
    const CAP_STREAMING: u32 = 0x0400_0000;
    const CAP_DEVICE_CAPS: u32 = 0x8000_0000;

    fn put(b: &mut [u8], o: usize, v: u32) {
        b[o..o + 4].copy_from_slice(&v.to_ne_bytes());
    }
    fn get(b: &[u8], o: usize) -> u32 {
        u32::from_ne_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
    }

    /// A V4L2 capture device streaming into memory-mapped buffers.
    pub struct V4l2Camera {
        fd: i32,
        path: PathBuf,
        bufs: Vec<(*mut libc::c_void, usize)>,
        pub width: u32,
        pub height: u32,
        pub pixel_format: u32,
        stride: usize,
        pub camera: CameraInfo,
        start: std::time::Instant,
    }

    // The mapped buffers belong to this value alone.
    unsafe impl Send for V4l2Camera {}

    impl V4l2Camera {
        fn ioctl(&self, req: u32, arg: &mut [u8], what: &str) -> Result<()> {
            // SAFETY: `arg` is a buffer of the size encoded in `req`, as the
            // kernel expects for this request.
            let r = unsafe { libc::ioctl(self.fd, req as _, arg.as_mut_ptr()) };
            if r < 0 {
                return Err(RobotIoError::file(&self.path, std::io::Error::new(std::io::Error::last_os_error().kind(), format!("{what}: {}", std::io::Error::last_os_error()))));
            }
            Ok(())
        }

        /// Opens `/dev/videoN`, asks for `width` x `height` YUYV and starts streaming.
        pub fn open(path: &Path, width: u32, height: u32, camera: CameraInfo) -> Result<Self> {
            let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| RobotIoError::malformed(path, "path contains a NUL byte"))?;
            // SAFETY: a valid C string; the descriptor is owned by the returned value.
            let fd = unsafe { libc::open(c.as_ptr(), libc::O_RDWR) };
            if fd < 0 {
                let e = std::io::Error::last_os_error();
                if e.kind() == std::io::ErrorKind::NotFound {
                    return Err(RobotIoError::malformed(path, format!("no such V4L2 camera device ({e}): is the camera connected? `ls /dev/video*` lists the devices there are")));
                }
                return Err(RobotIoError::file(path, e));
            }
            let mut cam = Self { fd, path: path.to_path_buf(), bufs: Vec::new(), width, height, pixel_format: PIX_YUYV, stride: 0, camera, start: std::time::Instant::now() };
            let mut cap = [0u8; SIZEOF_CAPABILITY];
            cam.ioctl(VIDIOC_QUERYCAP, &mut cap, "VIDIOC_QUERYCAP")?;
            let caps = get(&cap, 84);
            let dev = if caps & CAP_DEVICE_CAPS != 0 { get(&cap, 88) } else { caps };
            if dev & CAP_VIDEO_CAPTURE == 0 || dev & CAP_STREAMING == 0 {
                return Err(RobotIoError::malformed(path, "not a streaming video capture device"));
            }
            let mut fmt = [0u8; SIZEOF_FORMAT];
            put(&mut fmt, 0, BUF_TYPE_VIDEO_CAPTURE);
            // v4l2_pix_format at offset 8: width, height, pixelformat, field, bytesperline
            put(&mut fmt, 8, width);
            put(&mut fmt, 12, height);
            put(&mut fmt, 16, PIX_YUYV);
            cam.ioctl(VIDIOC_S_FMT, &mut fmt, "VIDIOC_S_FMT")?;
            cam.width = get(&fmt, 8);
            cam.height = get(&fmt, 12);
            cam.pixel_format = get(&fmt, 16);
            cam.stride = (get(&fmt, 24) as usize).max(cam.width as usize * 2);
            if cam.pixel_format != PIX_YUYV && cam.pixel_format != PIX_MJPEG {
                return Err(RobotIoError::malformed(path, format!("driver chose pixel format {:#010x}; only YUYV and MJPEG are supported", cam.pixel_format)));
            }
            let mut req = [0u8; SIZEOF_REQUESTBUFFERS];
            put(&mut req, 0, 4);
            put(&mut req, 4, BUF_TYPE_VIDEO_CAPTURE);
            put(&mut req, 8, MEMORY_MMAP);
            cam.ioctl(VIDIOC_REQBUFS, &mut req, "VIDIOC_REQBUFS")?;
            for i in 0..get(&req, 0) {
                let mut b = [0u8; SIZEOF_BUFFER];
                put(&mut b, 0, i);
                put(&mut b, 4, BUF_TYPE_VIDEO_CAPTURE);
                put(&mut b, 60, MEMORY_MMAP);
                cam.ioctl(VIDIOC_QUERYBUF, &mut b, "VIDIOC_QUERYBUF")?;
                let (offset, len) = (get(&b, 64), get(&b, 72) as usize);
                // SAFETY: maps the driver's buffer `i` as the kernel reported it.
                let p = unsafe { libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED, fd, offset as libc::off_t) };
                if p == libc::MAP_FAILED {
                    return Err(RobotIoError::file(path, std::io::Error::last_os_error()));
                }
                cam.bufs.push((p, len));
                cam.ioctl(VIDIOC_QBUF, &mut b, "VIDIOC_QBUF")?;
            }
            let mut ty = BUF_TYPE_VIDEO_CAPTURE.to_ne_bytes();
            cam.ioctl(VIDIOC_STREAMON, &mut ty, "VIDIOC_STREAMON")?;
            cam.camera.intrinsics = crate::types::CameraIntrinsics::from_hfov(cam.width, cam.height, cam.camera.intrinsics.hfov());
            Ok(cam)
        }

        /// Blocks for the next frame and converts it to RGB.
        pub fn next_frame(&mut self) -> Result<CameraFrame> {
            let mut b = [0u8; SIZEOF_BUFFER];
            put(&mut b, 4, BUF_TYPE_VIDEO_CAPTURE);
            put(&mut b, 60, MEMORY_MMAP);
            self.ioctl(VIDIOC_DQBUF, &mut b, "VIDIOC_DQBUF")?;
            let (idx, used) = (get(&b, 0) as usize, get(&b, 8) as usize);
            let Some(&(ptr, len)) = self.bufs.get(idx) else {
                return Err(RobotIoError::malformed(&self.path, format!("driver returned unknown buffer {idx}")));
            };
            // SAFETY: the buffer is mapped for `len` bytes and dequeued (ours until QBUF).
            let data = unsafe { std::slice::from_raw_parts(ptr as *const u8, used.min(len)) };
            let (w, h) = (self.width as usize, self.height as usize);
            let pixels = if self.pixel_format == PIX_MJPEG {
                image::load_from_memory(data).map(|i| i.to_rgb8().into_raw()).map_err(|source| RobotIoError::Image { path: self.path.clone(), source })
            } else {
                Ok(yuyv_to_rgb(data, w, h, self.stride))
            };
            self.ioctl(VIDIOC_QBUF, &mut b, "VIDIOC_QBUF")?;
            Ok(CameraFrame { stamp: self.start.elapsed().as_secs_f64(), camera: self.camera.clone(), format: PixelFormat::Rgb8, pixels: pixels?, truth_boxes: Vec::new() })
        }
    }

    impl Drop for V4l2Camera {
        fn drop(&mut self) {
            let mut ty = BUF_TYPE_VIDEO_CAPTURE.to_ne_bytes();
            let _ = self.ioctl(VIDIOC_STREAMOFF, &mut ty, "VIDIOC_STREAMOFF");
            for (p, len) in self.bufs.drain(..) {
                // SAFETY: unmapping exactly what open() mapped.
                unsafe { libc::munmap(p, len) };
            }
            // SAFETY: closing the descriptor this value owns.
            unsafe { libc::close(self.fd) };
        }
    }
}
