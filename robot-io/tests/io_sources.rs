//! Camera replay from a directory (the shared PETS frames) and the voice cue.

use std::path::Path;

use sheepdog_robot_io::audio::*;
use sheepdog_robot_io::camera::ImageDirSource;
use sheepdog_robot_io::types::{default_camera_rig, CameraIntrinsics};

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sheepdog-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn replays_the_shared_vtest_frames() {
    let dir = sheepdog_robot_io::shared_dir().join("data/vtest");
    assert!(dir.is_dir(), "missing shared data {}", dir.display());
    let cam = default_camera_rig().remove(0);
    let mut src = ImageDirSource::open(&dir, cam, 10.0).unwrap();
    assert_eq!(src.len(), 200);
    let f0 = src.next_frame().unwrap();
    let f1 = src.next_frame().unwrap();
    assert_eq!((f0.camera.intrinsics.width, f0.camera.intrinsics.height), (768, 576));
    assert_eq!(f0.pixels.len(), 768 * 576 * 3);
    assert_eq!((f0.stamp, f1.stamp), (0.0, 0.1));
    // 80-degree HFOV survives the rescale to 768 px
    assert!((f0.camera.intrinsics.hfov().to_degrees() - 80.0).abs() < 1e-9);
    assert_ne!(f0.pixels, f1.pixels);
}

#[test]
fn bad_images_are_skipped_and_counted() {
    let d = tmpdir("imgs");
    std::fs::write(d.join("0000.jpg"), b"not a jpeg").unwrap();
    image::RgbImage::from_pixel(4, 3, image::Rgb([10, 20, 30])).save(d.join("0001.png")).unwrap();
    let cam = default_camera_rig().remove(0);
    let mut src = ImageDirSource::open(&d, cam, 5.0).unwrap();
    let f = src.next_frame().unwrap();
    assert_eq!(&f.pixels[..3], &[10, 20, 30]);
    assert_eq!(f.stamp, 0.2, "second file in order");
    assert!(src.next_frame().is_none());
    assert_eq!(src.bad_images, 1);
    assert!(ImageDirSource::open(&tmpdir("empty"), default_camera_rig().remove(0), 5.0).is_err());
}

#[test]
fn default_rig_is_four_cameras_ninety_degrees_apart() {
    let rig = default_camera_rig();
    assert_eq!(rig.len(), 4);
    for (i, c) in rig.iter().enumerate() {
        assert!((c.intrinsics.hfov().to_degrees() - 80.0).abs() < 1e-9);
        // the optical axis (camera +z) in the robot frame points at 90 i degrees
        let axis = c.camera_from_robot.inverse().rotation * nalgebra::Vector3::z();
        let yaw = axis.y.atan2(axis.x).to_degrees();
        let want = [0.0, 90.0, 180.0, -90.0][i];
        assert!(((yaw - want + 540.0) % 360.0 - 180.0).abs() < 1e-9, "camera {i} yaw {yaw}");
    }
    let k = CameraIntrinsics::from_hfov(640, 480, 80f64.to_radians());
    assert!((k.fx - 320.0 / 40f64.to_radians().tan()).abs() < 1e-9);
}

#[test]
fn wav_round_trips_and_chime_is_half_a_second_or_more() {
    let d = tmpdir("wav");
    let pcm = synthesize_chime(SAMPLE_RATE);
    assert!((pcm.duration_s() - 0.85).abs() < 1e-3);
    let p = d.join("c.wav");
    write_wav(&p, &pcm).unwrap();
    let b = std::fs::read(&p).unwrap();
    assert_eq!(&b[0..4], b"RIFF");
    assert_eq!(u32::from_le_bytes(b[24..28].try_into().unwrap()), SAMPLE_RATE);
    assert_eq!(read_wav(&p).unwrap(), pcm);
    std::fs::write(d.join("bad.wav"), b"RIFF....WAVEjunk").unwrap();
    assert!(read_wav(&d.join("bad.wav")).is_err());
}

#[test]
fn default_cue_is_made_and_headless_playback_records_events() {
    let d = tmpdir("cue");
    let (path, origin) = ensure_default_cue(&d).unwrap();
    let pcm = read_wav(&path).unwrap();
    match origin {
        // espeak-ng speaks the sentence in a few seconds
        CueOrigin::EspeakNg => assert!(pcm.duration_s() > 2.0 && pcm.duration_s() < 10.0, "{}", pcm.duration_s()),
        CueOrigin::Chime => assert!((pcm.duration_s() - 0.85).abs() < 1e-3),
    }
    let mut out = HeadlessVoice::default();
    let a = out.play(1.0, &path).unwrap();
    let b = out.play(1.1, &path).unwrap();
    assert_eq!(a.t, 1.0);
    // the second cue waits for the first to finish
    assert!((b.t - (1.0 + pcm.duration_s())).abs() < 1e-9);
    assert_eq!(out.events.len(), 2);
    assert!(out.play(2.0, Path::new("/nonexistent.wav")).is_err());
}

#[test]
fn v4l2_request_numbers_match_the_kernel_headers() {
    use sheepdog_robot_io::v4l2::*;
    // values of the VIDIOC_* macros on 64-bit Linux
    assert_eq!(VIDIOC_QUERYCAP, 0x8068_5600);
    assert_eq!(VIDIOC_S_FMT, 0xC0D0_5605);
    assert_eq!(VIDIOC_REQBUFS, 0xC014_5608);
    assert_eq!(VIDIOC_QUERYBUF, 0xC058_5609);
    assert_eq!(VIDIOC_QBUF, 0xC058_560F);
    assert_eq!(VIDIOC_DQBUF, 0xC058_5611);
    assert_eq!(VIDIOC_STREAMON, 0x4004_5612);
    assert_eq!(VIDIOC_STREAMOFF, 0x4004_5613);
    assert_eq!(PIX_YUYV, 0x5659_5559);
}

#[test]
fn yuyv_converts_with_bt601_limited_range() {
    use sheepdog_robot_io::v4l2::yuyv_to_rgb;
    // white (Y 235), black (Y 16), then pure red in YUV (81, 90, 240)
    let src = [235, 128, 16, 128, 81, 90, 81, 240];
    let rgb = yuyv_to_rgb(&src, 4, 1, 8);
    assert_eq!(&rgb[0..3], &[255, 255, 255]);
    assert_eq!(&rgb[3..6], &[0, 0, 0]);
    for px in rgb[6..12].chunks(3) {
        assert!(px[0] >= 250 && px[1] <= 5 && px[2] <= 5, "{px:?}");
    }
    // short input: the missing row stays black instead of panicking
    assert_eq!(yuyv_to_rgb(&src, 4, 2, 8)[12..].iter().filter(|v| **v != 0).count(), 0);
}
