// Experiment (not committed): where our letterbox differs from the golden input.
fn main() {
    let bus = image::open("../shared/images/bus.jpg").unwrap().to_rgba8();
    let want = image::open("../shared/golden/yolov8n-bus-input640.png").unwrap().to_rgb8();
    let sizes = [sheepdog_engine::graph::ImageSize { width: 810, height: 1080 }];
    let mut out = vec![0.0f32; 3 * 640 * 640];
    sheepdog_engine::cpu::ops::letterbox(bus.as_raw(), &sizes, 640, 114.0 / 255.0, &mut out);
    let got = |x: usize, y: usize, c: usize| (out[c * 640 * 640 + y * 640 + x] * 255.0).round() as i32;
    let w = |x: u32, y: u32, c: usize| want.get_pixel(x, y)[c] as i32;
    for (dx, dy) in [(0i32, 0i32), (1, 0), (-1, 0), (0, 1), (0, -1)] {
        let mut sum = 0i64; let mut n = 0i64;
        for y in 10..630 { for x in 90..550 { for c in 0..3 {
            sum += (got(x, y, c) - w((x as i32 + dx) as u32, (y as i32 + dy) as u32, c)).abs() as i64; n += 1;
        }}}
        println!("shift ({dx},{dy}): mean abs {:.3}", sum as f64 / n as f64);
    }
    let mut pad = 0; for y in 0..640 { for x in 0..80 { pad += (got(x, y, 0) - w(x as u32, y as u32, 0)).abs(); } }
    println!("pad diff sum {pad}");
    // direct: source pixel vs golden at exact scale points (nearest)
    let mut s = 0i64; let mut n = 0i64;
    for y in 10..630u32 { for x in 90..550u32 { for c in 0..3 {
        let sx = ((x - 80) as f64 + 0.5) * 810.0 / 480.0 - 0.5; let sy = (y as f64 + 0.5) * 1080.0 / 640.0 - 0.5;
        let v = bus.get_pixel(sx.round() as u32, sy.round() as u32)[c] as i32;
        s += (v - w(x, y, c)).abs() as i64; n += 1;
    }}}
    println!("nearest source vs golden mean abs {:.3}", s as f64 / n as f64);
}
