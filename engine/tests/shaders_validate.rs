//! Every WGSL file in `shaders/` parses and validates with naga, as the
//! engine assembles it (activation snippet prepended where used).

use std::collections::BTreeSet;

use sheepdog_engine::shaders::{ALL, SNIPPETS};

#[test]
fn every_kernel_parses_and_validates() {
    for kernel in ALL {
        let src = kernel.source();
        let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}: {}", kernel.file, e.emit_to_string(&src)));
        let mut validator = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default());
        if let Err(e) = validator.validate(&module) {
            panic!("{}: {}", kernel.file, e.emit_to_string(&src));
        }
        assert!(module.entry_points.iter().any(|ep| ep.name == kernel.entry), "{} has no entry point {}", kernel.file, kernel.entry);
    }
}

#[test]
fn every_file_in_shaders_is_compiled_into_the_engine() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    let on_disk: BTreeSet<String> = std::fs::read_dir(&dir)
        .expect("shaders/ exists")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    let known: BTreeSet<String> = ALL.iter().map(|k| k.file.to_string()).chain(SNIPPETS.iter().map(|s| s.to_string())).collect();
    assert_eq!(on_disk, known);
}
