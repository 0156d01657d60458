//! PCD files (PCL's point cloud format, v0.7), so that PCL, CloudCompare
//! and Autoware open the robot's maps: read ASCII, binary and
//! binary_compressed (LZF), write ASCII and binary. Fields `x y z` are
//! required, `intensity` and `ring` kept when present, any other field
//! skipped; fields may come in any order with any `SIZE`/`TYPE`/`COUNT`
//! (the first element of a counted field is used). Errors name the file and
//! the header line or the byte offset.

use std::path::{Path, PathBuf};

use crate::cloud::PointCloud;
use crate::error::{LocalizationError, PcdPlace, Result};

/// What to do with a point whose x, y or z is not finite (PCL writes NaN
/// points into organised clouds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NanPolicy {
    /// An error naming the point (maps must be dense).
    #[default]
    Reject,
    /// Drop the point silently.
    Skip,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PcdReadOptions {
    pub nan: NanPolicy,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdEncoding {
    Ascii,
    Binary,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary,
    Compressed,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
    /// Byte offset of the field inside a binary point.
    offset: usize,
    /// Column of the field's first element in an ASCII line.
    column: usize,
}

#[derive(Debug)]
struct Header {
    fields: Vec<Field>,
    points: usize,
    encoding: Encoding,
    /// Byte offset of the first data byte.
    data_start: usize,
    /// Header line number of DATA (ASCII data lines follow it).
    data_line: usize,
}

impl Header {
    fn stride(&self) -> usize {
        self.fields.iter().map(|f| f.size * f.count).sum()
    }
    fn field(&self, name: &str) -> Option<&Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// Reads a PCD file, rejecting non-finite points.
pub fn read_pcd(path: &Path) -> Result<PointCloud> {
    read_pcd_with(path, PcdReadOptions::default())
}

pub fn read_pcd_with(path: &Path, options: PcdReadOptions) -> Result<PointCloud> {
    let bytes = std::fs::read(path).map_err(|source| LocalizationError::Io { path: path.to_path_buf(), source })?;
    parse_pcd(&bytes, path, options)
}

/// Parses PCD bytes; `path` only names the source in errors.
pub fn parse_pcd(bytes: &[u8], path: &Path, options: PcdReadOptions) -> Result<PointCloud> {
    let err = |at: PcdPlace, reason: String| LocalizationError::Pcd { path: path.to_path_buf(), at, reason };
    let header = parse_header(bytes).map_err(|(at, reason)| err(at, reason))?;
    let (x, y, z) = match (header.field("x"), header.field("y"), header.field("z")) {
        (Some(x), Some(y), Some(z)) => (x.clone(), y.clone(), z.clone()),
        _ => return Err(err(PcdPlace::Header, "FIELDS must include x, y and z".into())),
    };
    let intensity = header.field("intensity").cloned();
    let ring = header.field("ring").cloned();
    let wanted: Vec<&Field> = [Some(&x), Some(&y), Some(&z), intensity.as_ref(), ring.as_ref()].into_iter().flatten().collect();
    let rows = match header.encoding {
        Encoding::Ascii => ascii_rows(bytes, &header, &wanted),
        Encoding::Binary => binary_rows(bytes, &header, &wanted),
        Encoding::Compressed => compressed_rows(bytes, &header, &wanted),
    }
    .map_err(|(at, reason)| err(at, reason))?;
    let mut cloud = PointCloud {
        points: Vec::with_capacity(rows.len()),
        intensity: intensity.as_ref().map(|_| Vec::with_capacity(rows.len())),
        ring: ring.as_ref().map(|_| Vec::with_capacity(rows.len())),
    };
    for (i, (row, at)) in rows.iter().enumerate() {
        let p = [row[0] as f32, row[1] as f32, row[2] as f32];
        if !p.iter().all(|v| v.is_finite()) {
            match options.nan {
                NanPolicy::Reject => return Err(err(*at, format!("point {i} is not finite ({p:?}); read with NanPolicy::Skip to drop such points"))),
                NanPolicy::Skip => continue,
            }
        }
        cloud.points.push(p);
        if let Some(v) = cloud.intensity.as_mut() {
            v.push(row[3] as f32);
        }
        if let Some(v) = cloud.ring.as_mut() {
            let r = row[if intensity.is_some() { 4 } else { 3 }];
            v.push(if r.is_finite() { r.clamp(0.0, u16::MAX as f64) as u16 } else { 0 });
        }
    }
    Ok(cloud)
}

type Place = (PcdPlace, String);

fn parse_header(bytes: &[u8]) -> std::result::Result<Header, Place> {
    let mut fields: Vec<String> = Vec::new();
    let (mut sizes, mut kinds, mut counts): (Vec<usize>, Vec<u8>, Option<Vec<usize>>) = (Vec::new(), Vec::new(), None);
    let (mut width, mut height, mut points): (Option<usize>, Option<usize>, Option<usize>) = (None, None, None);
    let mut pos = 0usize;
    let mut line_no = 0usize;
    while pos < bytes.len() {
        line_no += 1;
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| (PcdPlace::Line(line_no), "header line is not UTF-8 text".to_string()))?;
        let line = line.trim();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = PcdPlace::Line(line_no);
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or_default();
        let rest: Vec<&str> = words.collect();
        let num = |s: &str| s.parse::<usize>().map_err(|_| (at, format!("{key}: `{s}` is not a non-negative integer")));
        let one = |rest: &[&str]| match rest {
            [v] => num(v),
            _ => Err((at, format!("{key} takes one value, got {}", rest.len()))),
        };
        match key {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => fields = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?,
            "TYPE" => {
                kinds = rest
                    .iter()
                    .map(|s| match *s {
                        "F" | "I" | "U" => Ok(s.as_bytes()[0]),
                        other => Err((at, format!("TYPE `{other}` is not F, I or U"))),
                    })
                    .collect::<std::result::Result<_, _>>()?
            }
            "COUNT" => counts = Some(rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?),
            "WIDTH" => width = Some(one(&rest)?),
            "HEIGHT" => height = Some(one(&rest)?),
            "POINTS" => points = Some(one(&rest)?),
            "DATA" => {
                let encoding = match rest.as_slice() {
                    ["ascii"] => Encoding::Ascii,
                    ["binary"] => Encoding::Binary,
                    ["binary_compressed"] => Encoding::Compressed,
                    _ => return Err((at, format!("DATA `{}` is not ascii, binary or binary_compressed", rest.join(" ")))),
                };
                let fields = build_fields(fields, sizes, kinds, counts, at)?;
                let wh = match (width, height) {
                    (Some(w), Some(h)) => Some(w.checked_mul(h).ok_or((at, "WIDTH x HEIGHT overflows".to_string()))?),
                    (Some(w), None) => Some(w),
                    _ => None,
                };
                let points = match (points, wh) {
                    (Some(p), Some(wh)) if p != wh => return Err((at, format!("POINTS {p} differs from WIDTH x HEIGHT {wh}"))),
                    (Some(p), _) | (None, Some(p)) => p,
                    (None, None) => return Err((PcdPlace::Header, "neither POINTS nor WIDTH is given".into())),
                };
                return Ok(Header { fields, points, encoding, data_start: pos, data_line: line_no });
            }
            other => return Err((at, format!("unknown header key `{other}`"))),
        }
    }
    Err((PcdPlace::Header, "no DATA line".into()))
}

fn build_fields(names: Vec<String>, sizes: Vec<usize>, kinds: Vec<u8>, counts: Option<Vec<usize>>, at: PcdPlace) -> std::result::Result<Vec<Field>, Place> {
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if names.is_empty() || sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err((at, format!("FIELDS ({}), SIZE ({}), TYPE ({}) and COUNT ({}) must have the same, non-zero length", names.len(), sizes.len(), kinds.len(), counts.len())));
    }
    let (mut offset, mut column) = (0, 0);
    let mut out = Vec::with_capacity(names.len());
    for (((name, size), kind), count) in names.into_iter().zip(sizes).zip(kinds).zip(counts) {
        let valid = match kind {
            b'F' => size == 4 || size == 8,
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !valid || count == 0 {
            return Err((at, format!("field `{name}`: SIZE {size} TYPE {} COUNT {count} is not a valid combination", kind as char)));
        }
        out.push(Field { name, size, kind, count, offset, column });
        offset += size * count;
        column += count;
    }
    Ok(out)
}

/// One scalar of `f` from its little-endian bytes.
fn scalar(b: &[u8], f: &Field) -> f64 {
    let mut w = [0u8; 8];
    w[..f.size].copy_from_slice(&b[..f.size]);
    match (f.kind, f.size) {
        (b'F', 4) => f32::from_le_bytes([w[0], w[1], w[2], w[3]]) as f64,
        (b'F', _) => f64::from_le_bytes(w),
        (b'U', 1) => w[0] as f64,
        (b'U', 2) => u16::from_le_bytes([w[0], w[1]]) as f64,
        (b'U', 4) => u32::from_le_bytes([w[0], w[1], w[2], w[3]]) as f64,
        (b'U', _) => u64::from_le_bytes(w) as f64,
        (_, 1) => w[0] as i8 as f64,
        (_, 2) => i16::from_le_bytes([w[0], w[1]]) as f64,
        (_, 4) => i32::from_le_bytes([w[0], w[1], w[2], w[3]]) as f64,
        _ => i64::from_le_bytes(w) as f64,
    }
}

/// Per point, the wanted fields' values and where the point starts.
type Rows = Vec<(Vec<f64>, PcdPlace)>;

fn ascii_rows(bytes: &[u8], h: &Header, wanted: &[&Field]) -> std::result::Result<Rows, Place> {
    let text = std::str::from_utf8(&bytes[h.data_start..]).map_err(|e| (PcdPlace::Byte(h.data_start + e.valid_up_to()), "ASCII data is not UTF-8 text".to_string()))?;
    let columns: usize = h.fields.iter().map(|f| f.count).sum();
    let mut rows = Vec::with_capacity(h.points);
    for (k, line) in text.lines().enumerate() {
        if rows.len() == h.points {
            break;
        }
        let line_no = h.data_line + 1 + k;
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.is_empty() {
            continue;
        }
        let at = PcdPlace::Line(line_no);
        if words.len() != columns {
            return Err((at, format!("point {} has {} values, the header declares {columns}", rows.len(), words.len())));
        }
        let row = wanted
            .iter()
            .map(|f| words[f.column].parse::<f64>().map_err(|_| (at, format!("field `{}`: `{}` is not a number", f.name, words[f.column]))))
            .collect::<std::result::Result<Vec<f64>, _>>()?;
        rows.push((row, at));
    }
    if rows.len() < h.points {
        return Err((PcdPlace::Byte(bytes.len()), format!("truncated: {} of {} points before the end of the file", rows.len(), h.points)));
    }
    Ok(rows)
}

fn binary_rows(bytes: &[u8], h: &Header, wanted: &[&Field]) -> std::result::Result<Rows, Place> {
    let stride = h.stride();
    let data = &bytes[h.data_start..];
    let need = h.points.checked_mul(stride).ok_or((PcdPlace::Header, "POINTS x point size overflows".to_string()))?;
    if data.len() < need {
        let whole = data.len() / stride.max(1);
        return Err((PcdPlace::Byte(h.data_start + whole * stride), format!("truncated: {} points of {stride} bytes need {need} data bytes, the file has {} (point {whole} is cut)", h.points, data.len())));
    }
    Ok((0..h.points)
        .map(|i| {
            let base = i * stride;
            (wanted.iter().map(|f| scalar(&data[base + f.offset..], f)).collect(), PcdPlace::Byte(h.data_start + base))
        })
        .collect())
}

fn compressed_rows(bytes: &[u8], h: &Header, wanted: &[&Field]) -> std::result::Result<Rows, Place> {
    let at = PcdPlace::Byte(h.data_start);
    let data = &bytes[h.data_start..];
    if data.len() < 8 {
        return Err((at, "truncated: binary_compressed data has no size words".into()));
    }
    let compressed = u32::from_le_bytes([data[0], data[1], data[2], data[3]]) as usize;
    let raw = u32::from_le_bytes([data[4], data[5], data[6], data[7]]) as usize;
    let need = h.points * h.stride();
    if raw != need {
        return Err((at, format!("binary_compressed holds {raw} bytes uncompressed, {} points of {} bytes need {need}", h.points, h.stride())));
    }
    if data.len() < 8 + compressed {
        return Err((PcdPlace::Byte(bytes.len()), format!("truncated: {compressed} compressed bytes declared, {} present", data.len() - 8)));
    }
    let soa = lzf_decompress(&data[8..8 + compressed], raw).map_err(|(off, why)| (PcdPlace::Byte(h.data_start + 8 + off), why))?;
    // Compressed data is stored field by field (all x, then all y, ...).
    Ok((0..h.points)
        .map(|i| {
            let row = wanted.iter().map(|f| scalar(&soa[f.offset * h.points + i * f.size * f.count..], f)).collect();
            (row, at)
        })
        .collect())
}

/// LZF decompression (liblzf's format, which PCL uses); errors carry the
/// offset into the compressed bytes.
fn lzf_decompress(input: &[u8], out_len: usize) -> std::result::Result<Vec<u8>, (usize, String)> {
    let mut out = Vec::with_capacity(out_len);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let run = ctrl + 1;
            let lit = input.get(ip..ip + run).ok_or((ip, format!("LZF literal of {run} bytes runs past the end")))?;
            out.extend_from_slice(lit);
            ip += run;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(ip).ok_or((ip, "LZF back reference cut short".to_string()))? as usize;
                ip += 1;
            }
            let low = *input.get(ip).ok_or((ip, "LZF back reference cut short".to_string()))? as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + low + 1;
            let start = out.len().checked_sub(back).ok_or((ip, format!("LZF back reference {back} bytes before the start")))?;
            for k in 0..len + 2 {
                let b = out[start + k];
                out.push(b);
            }
        }
        if out.len() > out_len {
            return Err((ip, format!("LZF data expands past the declared {out_len} bytes")));
        }
    }
    if out.len() != out_len {
        return Err((input.len(), format!("LZF data expands to {} bytes, {out_len} declared", out.len())));
    }
    Ok(out)
}

/// The PCD bytes of a cloud: fields `x y z` (F4), then `intensity` (F4)
/// and `ring` (U2) when the cloud has them.
pub fn encode_pcd(cloud: &PointCloud, encoding: PcdEncoding) -> Result<Vec<u8>> {
    cloud.check()?;
    let n = cloud.len();
    let (mut names, mut sizes, mut kinds) = (vec!["x", "y", "z"], vec!["4"; 3], vec!["F"; 3]);
    if cloud.intensity.is_some() {
        names.push("intensity");
        sizes.push("4");
        kinds.push("F");
    }
    if cloud.ring.is_some() {
        names.push("ring");
        sizes.push("2");
        kinds.push("U");
    }
    let data = match encoding {
        PcdEncoding::Ascii => "ascii",
        PcdEncoding::Binary => "binary",
    };
    let mut out = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        names.join(" "),
        sizes.join(" "),
        kinds.join(" "),
        vec!["1"; names.len()].join(" ")
    )
    .into_bytes();
    for i in 0..n {
        let p = cloud.points[i];
        let intensity = cloud.intensity.as_ref().map(|v| v[i]);
        let ring = cloud.ring.as_ref().map(|v| v[i]);
        match encoding {
            PcdEncoding::Ascii => {
                // `{}` prints the shortest text that parses back to the same f32.
                let mut line = format!("{} {} {}", p[0], p[1], p[2]);
                if let Some(v) = intensity {
                    line.push_str(&format!(" {v}"));
                }
                if let Some(r) = ring {
                    line.push_str(&format!(" {r}"));
                }
                line.push('\n');
                out.extend_from_slice(line.as_bytes());
            }
            PcdEncoding::Binary => {
                for v in p {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(v) = intensity {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(r) = ring {
                    out.extend_from_slice(&r.to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}

pub fn write_pcd(path: &Path, cloud: &PointCloud, encoding: PcdEncoding) -> Result<()> {
    let bytes = encode_pcd(cloud, encoding)?;
    std::fs::write(path, bytes).map_err(|source| LocalizationError::Io { path: PathBuf::from(path), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PointCloud {
        PointCloud {
            points: vec![[1.0, -2.5, 0.125], [1e-7, 3.4028235e38, -0.3], [123.456, -78.9, 0.0]],
            intensity: Some(vec![0.5, 100.0, 7.25]),
            ring: Some(vec![0, 15, 65535]),
        }
    }

    fn parse(bytes: &[u8]) -> Result<PointCloud> {
        parse_pcd(bytes, Path::new("test.pcd"), PcdReadOptions::default())
    }

    #[test]
    fn ascii_and_binary_round_trip_exactly() {
        for enc in [PcdEncoding::Ascii, PcdEncoding::Binary] {
            let cloud = sample();
            let back = parse(&encode_pcd(&cloud, enc).unwrap()).unwrap();
            assert_eq!(back, cloud, "{enc:?}");
            let xyz = PointCloud::from_points(cloud.points.clone());
            assert_eq!(parse(&encode_pcd(&xyz, enc).unwrap()).unwrap(), xyz, "{enc:?} xyz only");
        }
    }

    #[test]
    fn round_trips_through_a_file() {
        let dir = std::env::temp_dir().join(format!("sheepdog-pcd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cloud.pcd");
        write_pcd(&path, &sample(), PcdEncoding::Binary).unwrap();
        assert_eq!(read_pcd(&path).unwrap(), sample());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn reads_any_field_order_sizes_types_and_counts() {
        // ring as U1 first, a 2-count padding field, z as F8, intensity as I2.
        let header = "VERSION .7\nFIELDS ring _ z x y intensity\nSIZE 1 4 8 4 4 2\nTYPE U F F F F I\nCOUNT 1 2 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n";
        let mut bytes = header.as_bytes().to_vec();
        for (ring, z, x, y, i) in [(3u8, 0.25f64, 1.5f32, -2.0f32, -7i16), (9, -1.0, 4.0, 8.0, 300)] {
            bytes.push(ring);
            bytes.extend_from_slice(&[0u8; 8]);
            bytes.extend_from_slice(&z.to_le_bytes());
            bytes.extend_from_slice(&x.to_le_bytes());
            bytes.extend_from_slice(&y.to_le_bytes());
            bytes.extend_from_slice(&i.to_le_bytes());
        }
        let c = parse(&bytes).unwrap();
        assert_eq!(c.points, vec![[1.5, -2.0, 0.25], [4.0, 8.0, -1.0]]);
        assert_eq!(c.intensity, Some(vec![-7.0, 300.0]));
        assert_eq!(c.ring, Some(vec![3, 9]));
        // The same in ASCII, with a counted field before x and CRLF lines.
        let ascii = "FIELDS rgb normal x y z\r\nSIZE 4 4 4 4 4\r\nTYPE U F F F F\r\nCOUNT 1 3 1 1 1\r\nWIDTH 1\r\nPOINTS 1\r\nDATA ascii\r\n7 0 0 1 10.5 -3 2\r\n";
        let c = parse(ascii.as_bytes()).unwrap();
        assert_eq!(c.points, vec![[10.5, -3.0, 2.0]]);
        assert_eq!(c.intensity, None);
    }

    /// liblzf-style compression by hand: literals and one back reference.
    #[test]
    fn reads_binary_compressed() {
        // Two points x y z (F4), stored field by field: x0 x1 y0 y1 z0 z1.
        let values = [1.0f32, 2.0, 3.0, 3.0, 5.0, 6.0];
        let soa: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        // Literal of the first 12 bytes (x0 x1 y0), then y1 = y0 copied by a
        // back reference of 4 bytes (len 4 -> ctrl len field 2, offset 3),
        // then a literal of the last 8 bytes.
        let mut lzf = vec![11u8];
        lzf.extend_from_slice(&soa[..12]);
        lzf.extend_from_slice(&[(2 << 5) as u8, 3]);
        lzf.push(7);
        lzf.extend_from_slice(&soa[16..]);
        let mut bytes = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary_compressed\n".to_vec();
        bytes.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&(soa.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&lzf);
        let c = parse(&bytes).unwrap();
        assert_eq!(c.points, vec![[1.0, 3.0, 5.0], [2.0, 3.0, 6.0]]);
        // A back reference before the start is an error, not a panic.
        let mut bad = bytes.clone();
        let at = bad.len() - lzf.len() + 13;
        bad[at + 1] = 200;
        assert!(parse(&bad).unwrap_err().to_string().contains("back reference"));
    }

    fn message(bytes: &[u8]) -> String {
        parse(bytes).unwrap_err().to_string()
    }

    #[test]
    fn a_wrong_header_names_the_file_and_line() {
        let m = message(b"# comment\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
        assert!(m.starts_with("test.pcd: line 7:") && m.contains("same"), "{m}");
        let m = message(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\n");
        assert!(m.starts_with("test.pcd: line 3:") && m.contains("TYPE `Q`"), "{m}");
        let m = message(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nPOINTS 2\nDATA ascii\n");
        assert!(m.contains("line 6") && m.contains("POINTS 2 differs"), "{m}");
        let m = message(b"FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n");
        assert!(m.contains("header") && m.contains("x, y and z"), "{m}");
        let m = message(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n");
        assert!(m.contains("no DATA"), "{m}");
        let m = message(b"FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 1\nDATA ascii\n");
        assert!(m.contains("line 5") && m.contains("field `z`"), "{m}");
        let m = message(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n4 five 6\n");
        assert!(m.contains("line 7") && m.contains("`five`"), "{m}");
    }

    #[test]
    fn truncated_data_names_the_byte_or_point() {
        let full = encode_pcd(&sample(), PcdEncoding::Binary).unwrap();
        let cut = &full[..full.len() - 5];
        let m = message(cut);
        // 18-byte points: the third point (at data start + 36) is cut.
        let data_start = full.len() - 3 * 18;
        assert!(m.contains(&format!("byte {}", data_start + 36)) && m.contains("truncated"), "{m}");
        let ascii = encode_pcd(&sample(), PcdEncoding::Ascii).unwrap();
        let cut = &ascii[..ascii.len() - 20];
        let m = message(cut);
        assert!(m.contains("point 2 has") || m.contains("truncated"), "{m}");
        let m = message(&ascii[..ascii.len() - 45]);
        assert!(m.contains("truncated: 1 of 3 points") || m.contains("point 1 has"), "{m}");
    }

    #[test]
    fn nan_points_are_rejected_or_skipped() {
        let text = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nDATA ascii\n1 2 3\nnan nan nan\n4 5 6\n";
        let m = message(text);
        assert!(m.starts_with("test.pcd: line 7: point 1 is not finite"), "{m}");
        let c = parse_pcd(text, Path::new("t.pcd"), PcdReadOptions { nan: NanPolicy::Skip }).unwrap();
        assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let mut cloud = sample();
        cloud.points[2][1] = f32::NAN;
        let bin = encode_pcd(&cloud, PcdEncoding::Binary).unwrap();
        let m = message(&bin);
        assert!(m.contains(&format!("byte {}", bin.len() - 18)) && m.contains("point 2"), "{m}");
    }
}
