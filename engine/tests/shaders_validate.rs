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

/// Every uniform struct of `gpu::uniforms` has, for each kernel it serves,
/// the member names, byte offsets, scalar types and size of the uniform
/// block `p: Params` that kernel's WGSL declares (as naga lays it out).
#[test]
fn uniform_structs_match_the_wgsl_layouts() {
    let all = sheepdog_engine::gpu::uniforms::all();
    let covered: BTreeSet<&str> = all.iter().flat_map(|(_, _, _, kernels)| kernels.iter().map(|k| k.name)).collect();
    // Every kernel with a `Params` uniform has its struct here (the NDT
    // scorer's, with its matrices, is checked in tests/ndt.rs).
    for kernel in ALL.iter().filter(|k| !k.name.starts_with("ndt_")) {
        assert!(covered.contains(kernel.name), "{}: no uniform struct mirrors its Params", kernel.name);
    }
    for (name, fields, size, kernels) in all {
        for kernel in kernels {
            let src = kernel.source();
            let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}: {}", kernel.file, e.emit_to_string(&src)));
            let params: Vec<_> =
                module.global_variables.iter().filter(|(_, v)| v.space == naga::AddressSpace::Uniform && v.name.as_deref() == Some("p")).collect();
            assert_eq!(params.len(), 1, "{}: one uniform block `p`", kernel.file);
            let ty = &module.types[params[0].1.ty];
            let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{}: the uniform is not a struct", kernel.file) };
            let wgsl: Vec<(String, usize, String)> = members
                .iter()
                .map(|m| {
                    let scalar = match module.types[m.ty].inner {
                        naga::TypeInner::Scalar(naga::Scalar::U32) => "u32",
                        naga::TypeInner::Scalar(naga::Scalar::F32) => "f32",
                        ref other => panic!("{}: {:?} is {other:?}, not a u32 or f32 scalar", kernel.file, m.name),
                    };
                    (m.name.clone().unwrap_or_default(), m.offset as usize, scalar.to_string())
                })
                .collect();
            let rust: Vec<(String, usize, String)> = fields.iter().map(|(n, o, t)| (n.to_string(), *o, t.to_string())).collect();
            assert_eq!(rust, wgsl, "{name} against {}'s {}", kernel.file, ty.name.as_deref().unwrap_or("?"));
            assert_eq!(size, *span as usize, "{name}: size against {}", kernel.file);
        }
    }
}
