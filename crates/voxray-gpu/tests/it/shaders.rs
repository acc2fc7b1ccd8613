//! Every `.wgsl` file is parsed and validated with naga, without a GPU.

use voxray_gpu::shaders::{modules, TexelKind, WGSL_FILES};

fn validate(name: &str, source: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name} does not parse:\n{}", e.emit_to_string_with_path(source, name)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name} does not validate:\n{}", e.emit_to_string_with_path(source, name)));
    module
}

#[test]
fn every_wgsl_file_is_listed() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .expect("src/")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = WGSL_FILES.iter().map(|(n, _)| n.to_string()).collect();
    listed.sort();
    assert_eq!(on_disk, listed, "shaders::WGSL_FILES must list every .wgsl file in src/");
    // The embedded text is the file's text.
    for (name, source) in WGSL_FILES {
        assert_eq!(std::fs::read_to_string(dir.join(name)).expect("read"), source, "{name}");
    }
}

#[test]
fn every_module_validates_and_every_file_is_in_one() {
    let modules = modules();
    for (name, files, source, entry) in &modules {
        let module = validate(&format!("{name} ({})", files.join(" + ")), source);
        let e = module.entry_points.iter().find(|e| e.name == *entry).unwrap_or_else(|| panic!("{name}: no {entry}"));
        assert_eq!(e.stage, naga::ShaderStage::Compute);
        assert_eq!(e.workgroup_size, [8, 8, 1]);
    }
    for (file, _) in WGSL_FILES {
        assert!(modules.iter().any(|(_, files, _, _)| files.contains(&file)), "{file} is in no validated module");
    }
    // The single-volume preludes are complete modules on their own too.
    for kind in TexelKind::ALL {
        let (name, source) = kind.prelude();
        validate(name, source);
    }
}
