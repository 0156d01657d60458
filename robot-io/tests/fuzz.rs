//! Random bytes into every decoder: none may panic; bad input is an error.

use std::io::Cursor;
use std::path::Path;

use proptest::prelude::*;
use sheepdog_robot_io::laikago::{sdk3, HighCmd, HighState};
use sheepdog_robot_io::pcap::{parse_udp_frame, PcapReader};
use sheepdog_robot_io::rs16::{DifopPacket, MsopEncoder, MsopPacket, Rs16Decoder, CHANNELS, MSOP_MAGIC, PACKET_LEN};

fn valid_msop() -> Vec<u8> {
    let mut enc = MsopEncoder::default();
    let r = [Some((5.0, 10u8)); CHANNELS];
    for i in 0..24u16 {
        if let Some(p) = enc.push_firing(10.0, i * 20, &r) {
            return p.to_vec();
        }
    }
    unreachable!("24 firings make a packet")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..1400)) {
        let _ = MsopPacket::decode(&bytes);
        let _ = DifopPacket::decode(&bytes);
        let _ = HighCmd::decode(&bytes);
        let _ = HighState::decode(&bytes);
        let _ = sdk3::HighCmd::decode(&bytes);
        let _ = sdk3::HighState::decode(&bytes);
        let _ = parse_udp_frame(&bytes);
        let mut dec = Rs16Decoder::default();
        let _ = dec.push_packet(&bytes, &mut Vec::new());
        if let Ok(mut r) = PcapReader::new(Cursor::new(bytes.clone()), Path::new("fuzz")) {
            for _ in 0..64 { match r.next_udp() { Ok(Some(_)) => {}, _ => break } }
        }
    }

    #[test]
    fn random_files_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), text in "\\PC{0,200}") {
        let p = Path::new("fuzz");
        let mut mcap = sheepdog_robot_io::mcap::MAGIC.to_vec();
        mcap.extend_from_slice(&bytes);
        let _ = sheepdog_robot_io::mcap::McapFile::parse(&bytes, p);
        let _ = sheepdog_robot_io::mcap::McapFile::parse(&mcap, p);
        let mut wav = b"RIFF\0\0\0\0WAVE".to_vec();
        wav.extend_from_slice(&bytes);
        let _ = sheepdog_robot_io::audio::parse_wav(&bytes, p);
        let _ = sheepdog_robot_io::audio::parse_wav(&wav, p);
        let _ = sheepdog_robot_io::sim::peds::Trajectories::parse(&text, p);
        let _ = sheepdog_robot_io::sim::world::WorldSpec::from_toml(&text, p);
        let _ = sheepdog_robot_io::sim::peds::Trajectories::parse(&String::from_utf8_lossy(&bytes), p);
    }

    #[test]
    fn right_length_random_msop_never_panics(mut body in proptest::collection::vec(any::<u8>(), PACKET_LEN..=PACKET_LEN)) {
        body[0..8].copy_from_slice(&MSOP_MAGIC);
        let mut dec = Rs16Decoder::default();
        let mut out = Vec::new();
        let _ = dec.push_packet(&body, &mut out);
        let _ = MsopPacket::decode(&body);
    }

    #[test]
    fn mutated_valid_packets_never_panic(flips in proptest::collection::vec((0usize..PACKET_LEN, any::<u8>()), 1..20)) {
        let mut p = valid_msop();
        for (i, v) in flips { p[i] = v; }
        let mut dec = Rs16Decoder::default();
        let _ = dec.push_packet(&p, &mut Vec::new());
        let mut c = HighCmd::default().encode().to_vec();
        let mut s = HighState::default().encode().to_vec();
        let (cl, sl) = (c.len(), s.len());
        for (k, b) in p.iter().take(8).enumerate() { c[(k * 17) % cl] ^= b; s[(k * 31) % sl] ^= b; }
        let _ = HighCmd::decode(&c);
        let _ = HighState::decode(&s);
        // and a valid MCAP file with the same bytes flipped (lengths, opcodes)
        let mut w = sheepdog_robot_io::mcap::McapWriter::new(Vec::new()).unwrap();
        let sid = w.add_schema("foxglove.Log", "jsonschema", b"{}").unwrap();
        let ch = w.add_channel(sid, "/log", "json").unwrap();
        w.write_message(ch, 5, b"{}").unwrap();
        let mut m = w.finish().unwrap();
        let ml = m.len();
        for (k, b) in p.iter().take(12).enumerate() { m[(k * 13 + 8) % ml] ^= b; }
        let _ = sheepdog_robot_io::mcap::McapFile::parse(&m, Path::new("fuzz.mcap"));
    }
}
