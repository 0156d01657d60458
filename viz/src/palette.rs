//! Colours shared by every picture: the social levels as the seed paper
//! draws them, and Ultralytics' 20-colour palette for IDs and classes (so
//! tracked frames look like the tools people know).

use image::Rgb;

pub const SAFE: Rgb<u8> = Rgb([0, 170, 0]);
pub const WARNING: Rgb<u8> = Rgb([235, 170, 0]);
pub const DANGER: Rgb<u8> = Rgb([225, 0, 0]);
/// Outline under thick lines and around markers (near black).
pub const INK: Rgb<u8> = Rgb([25, 25, 25]);
pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

/// Ultralytics' `Colors` palette, in its order.
pub const ULTRALYTICS: [[u8; 3]; 20] = [
    [255, 56, 56], [255, 157, 151], [255, 112, 31], [255, 178, 29], [207, 210, 49],
    [72, 249, 10], [146, 204, 23], [61, 219, 134], [26, 147, 52], [0, 212, 187],
    [44, 153, 168], [0, 194, 255], [52, 69, 147], [100, 115, 255], [0, 24, 236],
    [132, 56, 255], [82, 0, 133], [203, 56, 255], [255, 149, 200], [255, 55, 199],
];

/// The colour of a track ID or class index (Ultralytics' palette, cycled).
pub fn id_colour(id: u64) -> Rgb<u8> {
    Rgb(ULTRALYTICS[(id % ULTRALYTICS.len() as u64) as usize])
}

/// Black or white, whichever reads better on `bg` (Rec. 601 luma).
pub fn text_colour_on(bg: Rgb<u8>) -> Rgb<u8> {
    let luma = 0.299 * bg[0] as f32 + 0.587 * bg[1] as f32 + 0.114 * bg[2] as f32;
    if luma > 150.0 { INK } else { WHITE }
}

/// `c` mixed with `over` by `alpha` (0: c, 1: over).
pub fn mix(c: Rgb<u8>, over: Rgb<u8>, alpha: f32) -> Rgb<u8> {
    let a = alpha.clamp(0.0, 1.0);
    Rgb([0, 1, 2].map(|i| (c[i] as f32 * (1.0 - a) + over[i] as f32 * a).round() as u8))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_colour_contrasts() {
        assert_eq!(text_colour_on(Rgb([255, 255, 0])), INK);
        assert_eq!(text_colour_on(DANGER), WHITE);
        assert_eq!(id_colour(21), Rgb(ULTRALYTICS[1]));
        assert_eq!(mix(Rgb([0, 0, 0]), Rgb([200, 100, 50]), 0.5), Rgb([100, 50, 25]));
    }
}
